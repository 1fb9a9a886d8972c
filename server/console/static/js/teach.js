// The teach page: the live image of one camera; a click (a 7x7 box of image
// pixels around it) or a dragged box is fitted by the daemon without being
// applied (/api/teach/preview), its H/S/V box shown and its mask watched
// live ("preview" view); Save teaches it to the chosen marker (/api/teach,
// control role: a read token gets 403, shown here).
import { startPage, watch, api, el, say, ImageCanvas, cameraSelect } from './common.js';

const CLICK_BOX = 7;  // image pixels
const $ = (id) => document.getElementById(id);

let info = null;
let camera = 0;
let rect = null;   // {x, y, width, height} in image pixels
let box = null;    // fitted {hue_min, hue_max, sat_min, val_min}
let drag = null;   // [x, y] where the mouse went down, image pixels
let dragNow = null;

const image = new ImageCanvas($('image'), drawOverlay);
const preview = new ImageCanvas($('preview'));

function drawOverlay(ctx) {
  ctx.lineWidth = 2;
  if (rect) {
    ctx.strokeStyle = '#4fc3f7';
    ctx.strokeRect(rect.x - 0.5, rect.y - 0.5, rect.width + 1, rect.height + 1);
  }
  if (drag && dragNow) {
    ctx.strokeStyle = '#fdd835';
    ctx.strokeRect(drag[0], drag[1], dragNow[0] - drag[0], dragNow[1] - drag[1]);
  }
}

function sendWatch() {
  const views = [{ camera, view: 'image', blobs: false }];
  if (box) views.push({ camera, view: 'preview', box });
  watch(views);
}

function imageSize() {
  const c = (info && info.cameras || []).find((k) => k.index === camera);
  return [c ? c.width : image.canvas.width, c ? c.height : image.canvas.height];
}

// A box of image pixels, clamped to the image, at least 1x1.
function clampRect(x0, y0, x1, y1) {
  const [w, h] = imageSize();
  const left = Math.max(0, Math.min(w - 1, Math.round(Math.min(x0, x1))));
  const top = Math.max(0, Math.min(h - 1, Math.round(Math.min(y0, y1))));
  const right = Math.max(left + 1, Math.min(w, Math.round(Math.max(x0, x1))));
  const bottom = Math.max(top + 1, Math.min(h, Math.round(Math.max(y0, y1))));
  return { x: left, y: top, width: right - left, height: bottom - top };
}

function showBox(b) {
  for (const k of ['hue_min', 'hue_max', 'sat_min', 'val_min']) {
    $(k).textContent = b && typeof b[k] === 'number' ? b[k].toFixed(1) : '—';
  }
  $('rect').textContent = rect ? `${rect.x},${rect.y} ${rect.width}×${rect.height}` : '—';
}

async function fit() {
  showBox(null);
  say($('message'), 'fitting…');
  try {
    box = await api('POST', '/api/teach/preview', { camera, ...rect });
    showBox(box);
    say($('message'), 'fitted: check the mask, then save');
    $('save').disabled = false;
  } catch (e) {
    box = null;
    $('save').disabled = true;
    say($('message'), `preview: ${e.message}`, true);
  }
  sendWatch();
  image.redraw();
}

const canvas = $('image');
canvas.addEventListener('mousedown', (event) => {
  drag = image.toImage(event);
  dragNow = null;
});
canvas.addEventListener('mousemove', (event) => {
  if (!drag) return;
  dragNow = image.toImage(event);
  image.redraw();
});
canvas.addEventListener('mouseup', (event) => {
  if (!drag) return;
  const end = image.toImage(event);
  const r = canvas.getBoundingClientRect();
  const cssDistance = Math.hypot(end[0] - drag[0], end[1] - drag[1]) * (r.width / canvas.width);
  if (cssDistance < 4) {
    const half = (CLICK_BOX - 1) / 2;
    const cx = Math.floor(end[0]);
    const cy = Math.floor(end[1]);
    rect = clampRect(cx - half, cy - half, cx + half + 1, cy + half + 1);
  } else {
    rect = clampRect(drag[0], drag[1], end[0], end[1]);
  }
  drag = null;
  dragNow = null;
  fit();
});

$('save').addEventListener('click', async () => {
  const marker = $('marker').value;
  if (!rect || !marker) return;
  say($('message'), 'teaching…');
  try {
    // The box previewed on the frame that was clicked, so a marker that
    // moved since is still taught what the operator saw.
    const r = await api('POST', '/api/teach', { camera, ...rect, marker, ...(box ? { box } : {}) });
    say($('message'), `saved ${r.marker}: hue ${r.hue_min}–${r.hue_max}, sat ≥ ${r.sat_min}, val ≥ ${r.val_min}`);
    info = await api('GET', '/api/info');
    window.cvbar.info = info;
    showMarkers();
  } catch (e) {
    say($('message'), `save: ${e.message}`, true);
  }
});

function showMarkers() {
  const table = $('markers');
  table.replaceChildren(el('tr', {},
    ...['marker', 'colour', 'hue min', 'hue max', 'sat min', 'val min'].map((h) => el('th', { text: h }))));
  for (const m of info.markers || []) {
    table.append(el('tr', { 'data-marker': m.name }, el('td', { text: m.name }), el('td', { text: m.colour }),
      ...['hue_min', 'hue_max', 'sat_min', 'val_min'].map((k) => el('td', { text: String(m[k]) }))));
  }
}

startPage({
  page: 'teach',
  onInfo: (i) => {
    info = i;
    const select = cameraSelect(info, () => {
      camera = Number(select.value);
      rect = null;
      box = null;
      $('save').disabled = true;
      showBox(null);
      sendWatch();
    });
    select.id = 'camera';
    $('camera-slot').replaceChildren(select);
    camera = Number(select.value || 0);
    const markers = $('marker');
    markers.replaceChildren(...(info.markers || []).map((m) =>
      el('option', { value: m.name, text: `${m.name} (${m.colour})` })));
    showMarkers();
    sendWatch();
  },
  onImage: (header, jpeg) => {
    if (header.camera !== camera) return;
    if (header.view === 'image') image.show(jpeg);
    else if (header.view === 'preview') preview.show(jpeg);
  },
});

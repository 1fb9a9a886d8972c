// The reconstruction page: the 3D view (scene.js), a tile per camera with
// its blobs (from state.blobs, drawn here so that they can be clicked: a
// click asks /api/epipolar and draws the lines in the other tiles), the
// markers' reprojection errors per camera, and the plots (plots.js).
//
// Test hook: window.cvbar.headInScene() -> [x, y, z], the head mesh's world
// position read from the three.js scene graph; window.cvbar.headState is the
// state message that last placed it (its seq, its truth).
import { startPage, watch, api, el, fmt, say, colourOf, clipLine, ImageCanvas } from './common.js';
import { Scene } from './scene.js';
import { Plots } from './plots.js';

const $ = (id) => document.getElementById(id);
const scene = new Scene($('scene'));
let plots = null;
const tiles = new Map();  // camera -> {image: ImageCanvas, blobs: [], lines: [], picked}
let state = null;

window.cvbar.headInScene = () => scene.headInScene();
window.cvbar.headState = null;

function drawTile(camera) {
  return (ctx) => {
    const tile = tiles.get(camera);
    for (const b of tile.blobs) {
      const r = Math.max(3, Math.sqrt((b.area || 20) / Math.PI));
      ctx.strokeStyle = colourOf(b.colour);
      ctx.lineWidth = tile.picked === b.id ? 4 : 2;
      ctx.beginPath();
      ctx.arc(b.x, b.y, r + 3, 0, 2 * Math.PI);
      ctx.stroke();
    }
    ctx.strokeStyle = '#fdd835';
    ctx.lineWidth = 2;
    for (const l of tile.lines) {
      // The curve under the camera's distortion where the daemon gives it,
      // else the straight line of the ideal pinhole.
      const pts = Array.isArray(l.points) ? l.points.filter((p) => Array.isArray(p) && p.length >= 2) : [];
      if (pts.length >= 2) {
        ctx.beginPath();
        pts.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
        ctx.stroke();
        continue;
      }
      const seg = clipLine(l.a, l.b, l.c, ctx.canvas.width, ctx.canvas.height);
      if (!seg) continue;
      ctx.beginPath();
      ctx.moveTo(seg[0][0], seg[0][1]);
      ctx.lineTo(seg[1][0], seg[1][1]);
      ctx.stroke();
    }
  };
}

async function pick(camera, event) {
  const tile = tiles.get(camera);
  const [x, y] = tile.image.toImage(event);
  let best = null;
  for (const b of tile.blobs) {
    const d = Math.hypot(b.x - x, b.y - y);
    if (d < 25 && (!best || d < best.d)) best = { blob: b, d };
  }
  for (const t of tiles.values()) {
    t.lines = [];
    t.picked = null;
  }
  const at = best ? [best.blob.x, best.blob.y] : [x, y];
  if (best) tile.picked = best.blob.id;
  try {
    const r = await api('GET', `/api/epipolar?camera=${camera}&x=${at[0].toFixed(2)}&y=${at[1].toFixed(2)}`);
    for (const line of r.lines || []) {
      const t = tiles.get(line.camera);
      if (t && line.camera !== camera) t.lines.push(line);
    }
    say($('message'), `camera ${camera} at (${at[0].toFixed(1)}, ${at[1].toFixed(1)}): ` +
      `${(r.lines || []).length} epipolar lines`);
  } catch (e) {
    say($('message'), `epipolar: ${e.message}`, true);
  }
  for (const t of tiles.values()) t.image.redraw();
}

function buildTiles(info) {
  const root = $('tiles');
  root.replaceChildren();
  tiles.clear();
  for (const c of info.cameras || []) {
    const canvas = el('canvas', { class: 'camera', 'data-camera': c.index, width: c.width || 640, height: c.height || 480 });
    const tile = { blobs: [], lines: [], picked: null };
    tiles.set(c.index, tile);
    tile.image = new ImageCanvas(canvas, drawTile(c.index));
    canvas.addEventListener('click', (event) => pick(c.index, event));
    root.append(el('div', { class: 'tile' }, el('b', { text: `${c.index}: ${c.name || 'camera'}` }), canvas));
  }
  watch([...tiles.keys()].map((camera) => ({ camera, view: 'image', blobs: false })));
}

function markerTable(s, info) {
  const cameras = (info && info.cameras) || [];
  const head = el('tr', {}, el('th', { text: 'marker' }), el('th', { text: 'position (m)' }),
    ...cameras.map((c) => el('th', { text: `cam ${c.index} px` })));
  const rows = (s.markers || []).map((m, i) => el('tr', {},
    el('td', {}, el('span', { class: 'swatch', style: `background:${colourOf(m.colour)}` }), ` ${m.colour || i}`),
    el('td', { text: Array.isArray(m.position) ? m.position.map((v) => fmt(v, 3)).join(', ') : '—' }),
    ...cameras.map((c, k) => {
      const e = Array.isArray(m.reprojection_px) ? m.reprojection_px[k] : null;
      return el('td', { text: e === null || e === undefined ? '—' : fmt(e, 2) });
    })));
  $('markers').replaceChildren(head, ...rows);
}

let lastTable = 0;
function onState(s) {
  state = s;
  if (!window.cvbar.info) return;  // the head is known from /api/info
  scene.setState(s);
  if (scene.head) window.cvbar.headState = s;
  const blobs = Array.isArray(s.blobs) ? s.blobs : [];
  for (const [camera, tile] of tiles) tile.blobs = Array.isArray(blobs[camera]) ? blobs[camera] : [];
  if (plots) plots.add(s);
  const now = performance.now();
  if (now - lastTable > 250) {
    lastTable = now;
    markerTable(s, window.cvbar.info);
  }
}

startPage({
  page: 'reconstruction',
  onInfo: (info) => {
    scene.setInfo(info);
    plots = new Plots(scene.headName());
    buildTiles(info);
    if (state) markerTable(state, info);
  },
  onState,
  onImage: (header, jpeg) => {
    const tile = tiles.get(header.camera);
    if (tile && header.view === 'image') tile.image.show(jpeg);
  },
});

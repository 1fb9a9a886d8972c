// The cameras page: one tile per rig camera with its live image in the view
// the operator picks (image, motion mask, colour mask of one class or all),
// blobs drawn by the daemon on request, the camera's figures from
// state.stats.cameras, its V4L2 controls where it has some
// (/api/camera/controls, set through /api/camera/control), and the V4L2
// devices of the machine (/api/devices) with a one-frame preview of those
// not in the rig (/api/device.jpg).
import { cvbar, startPage, watch, api, el, fmt, say, ImageCanvas } from './common.js';

const tiles = [];  // {camera, view, colour, blobs, image: ImageCanvas, figures, controls, message}

function viewOptions(info) {
  const options = [['image', 'image'], ['motion', 'motion mask'], ['colour:all', 'colour mask: all']];
  for (const c of info.colours || []) options.push([`colour:${c}`, `colour mask: ${c}`]);
  return options;
}

function sendWatch() {
  watch(tiles.map((t) => {
    const v = { camera: t.camera, view: t.view, blobs: t.blobs };
    if (t.view === 'colour') v.colour = t.colour;
    return v;
  }));
}

// One input per V4L2 control (GET /api/camera/controls): a slider for an
// integer, a checkbox for a boolean, a list for a menu. A change is POSTed
// (/api/camera/control: set live and stored in the config file), then the
// list is read again, since an automatic mode turns others on or off.
function controlInput(tile, c, canSet) {
  const disabled = !canSet || c.read_only || c.inactive;
  let input;
  let read = () => Number(input.value);
  if (c.type === 'boolean') {
    input = el('input', { type: 'checkbox', checked: c.value !== 0 });
    read = () => (input.checked ? 1 : 0);
  } else if (Array.isArray(c.menu)) {
    input = el('select', {});
    for (const m of c.menu) {
      input.append(el('option', { value: m.value, text: m.name, selected: m.value === c.value }));
    }
  } else {
    input = el('input', { type: 'range', min: c.min, max: c.max, step: c.step, value: c.value });
  }
  input.setAttribute('data-control', c.name);
  input.disabled = disabled;
  const shown = el('span', { class: 'figures', text: c.type === 'integer' ? String(c.value) : '' });
  input.addEventListener('input', () => {
    if (c.type === 'integer') shown.textContent = input.value;
  });
  input.addEventListener('change', () => {
    setControl(tile, c.name, read());
  });
  const title = `${c.label || c.name}: ${c.min}..${c.max}, default ${c.default}` +
    (c.inactive ? ' (inactive: its automatic mode is on)' : '');
  return el('label', { title }, `${c.name} `, input, ' ', shown);
}

async function setControl(tile, name, value) {
  try {
    const r = await api('POST', '/api/camera/control', { camera: tile.camera, name, value });
    say(tile.message, `${name} = ${r.control ? r.control.value : value}` +
      (r.saved ? ' (saved in the config)' : ' (live only: no config file)'));
  } catch (e) {
    say(tile.message, e.message, true);
  }
  await loadControls(tile);
}

// Never rejects: a camera without controls (404) shows none.
async function loadControls(tile) {
  try {
    const r = await api('GET', `/api/camera/controls?camera=${tile.camera}`);
    const list = Array.isArray(r.controls) ? r.controls : [];
    const canSet = !cvbar.info || cvbar.info.role !== 'read';
    tile.controls.replaceChildren(...list.map((c) => controlInput(tile, c, canSet)));
    if (list.length === 0) tile.controls.replaceChildren(el('span', { class: 'hint', text: 'no controls' }));
  } catch (e) {
    tile.controls.replaceChildren(el('span', { class: e.status === 404 ? 'hint' : 'error', text: e.message }));
  }
}

function buildTiles(info) {
  const root = document.getElementById('tiles');
  root.replaceChildren();
  tiles.length = 0;
  for (const camera of info.cameras || []) {
    const tile = { camera: camera.index, view: 'image', colour: 'all', blobs: false };
    const canvas = el('canvas', {
      class: 'camera', 'data-camera': camera.index,
      width: camera.width || 640, height: camera.height || 480,
    });
    tile.image = new ImageCanvas(canvas);
    const select = el('select', { 'data-role': 'view' });
    for (const [value, label] of viewOptions(info)) select.append(el('option', { value, text: label }));
    select.addEventListener('change', () => {
      const [view, colour] = select.value.split(':');
      tile.view = view;
      tile.colour = colour || 'all';
      sendWatch();
    });
    const blobs = el('input', { type: 'checkbox', 'data-role': 'blobs' });
    blobs.addEventListener('change', () => {
      tile.blobs = blobs.checked;
      sendWatch();
    });
    tile.figures = el('div', { class: 'figures', text: 'no figures yet' });
    tile.message = el('div', { class: 'message' });
    tile.controls = el('div', { class: 'row controls-list' });
    const node = el('div', { class: 'tile', 'data-camera': camera.index },
      el('div', { class: 'row' }, el('b', { text: `${camera.index}: ${camera.name || 'camera'}` }),
        el('span', { class: 'figures', text: `${camera.width}×${camera.height}` }),
        select, el('label', {}, blobs, ' blobs')),
      canvas, tile.figures, tile.controls, tile.message);
    root.append(node);
    tiles.push(tile);
  }
  if (tiles.length === 0) root.append(el('p', { class: 'hint', text: 'the rig has no camera' }));
  sendWatch();
}

// One frame of a device not in the rig (GET /api/device.jpg), below its row.
async function preview(device, button, target) {
  button.disabled = true;
  try {
    const jpeg = await api('GET', `/api/device.jpg?path=${encodeURIComponent(device.path)}`);
    const img = el('img', { class: 'camera', alt: `${device.path} preview` });
    img.src = URL.createObjectURL(jpeg);
    img.addEventListener('load', () => URL.revokeObjectURL(img.src), { once: true });
    target.replaceChildren(img);
  } catch (e) {
    target.replaceChildren(el('span', { class: 'error', text: e.message }));
  } finally {
    button.disabled = false;
  }
}

async function loadDevices() {
  const target = document.getElementById('devices');
  try {
    const devices = await api('GET', '/api/devices');
    if (!Array.isArray(devices) || devices.length === 0) {
      target.replaceChildren(el('p', { class: 'hint',
        text: 'no V4L2 device on this machine (the synthetic source needs none)' }));
      return;
    }
    const table = el('table', { class: 'numbers' },
      el('tr', {}, ...['path', 'card', 'driver', 'in rig', ''].map((h) => el('th', { text: h }))));
    for (const d of devices) {
      const shown = el('td', { colspan: 5 });
      const row = el('tr', { hidden: true }, shown);
      let action = '';
      if (!d.in_rig) {
        action = el('button', { type: 'button', 'data-preview': d.path, text: 'Preview' });
        action.addEventListener('click', () => {
          row.hidden = false;
          preview(d, action, shown);
        });
      }
      table.append(el('tr', {}, el('td', { text: d.path }), el('td', { text: d.card || '' }),
        el('td', { text: d.driver || '' }), el('td', { text: d.in_rig ? 'yes' : 'no' }),
        el('td', {}, action)), row);
    }
    const note = devices.some((d) => !d.in_rig)
      ? el('p', { class: 'hint', text: 'a device not in the rig is added through the config (source.cameras)' })
      : null;
    target.replaceChildren(table, note || '');
    // Only a rig of V4L2 devices has controls (the synthetic rig has none:
    // no request, so no 404 in the browser's console).
    if (devices.some((d) => d.in_rig)) for (const tile of tiles) await loadControls(tile);
  } catch (e) {
    target.replaceChildren(el('p', { class: 'error', text: `devices: ${e.message}` }));
  }
}

function onState(state) {
  const cameras = (state.stats && state.stats.cameras) || [];
  for (const tile of tiles) {
    const c = cameras[tile.camera];
    if (!c) continue;
    tile.figures.textContent = `${fmt(c.fps)} fps · ${c.frames ?? '—'} frames · ${c.dropped ?? '—'} dropped · ` +
      `${c.missing ?? '—'} missing · ${c.bad_size ?? '—'} bad · ` +
      (c.connected === false ? 'DISCONNECTED' : 'connected');
  }
}

function onImage(header, jpeg) {
  const tile = tiles.find((t) => t.camera === header.camera && t.view === header.view);
  if (tile) tile.image.show(jpeg);
}

startPage({
  page: 'cameras',
  onInfo: (info) => {
    buildTiles(info);
    loadDevices();
  },
  onState,
  onImage,
});

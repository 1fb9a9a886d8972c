// The cameras page: one tile per rig camera with its live image in the view
// the operator picks (image, motion mask, colour mask of one class or all),
// blobs drawn by the daemon on request, the camera's figures from
// state.stats.cameras, its V4L2 controls where it has some, and the V4L2
// devices of the machine (/api/devices).
import { startPage, watch, api, el, fmt, say, ImageCanvas } from './common.js';

const tiles = [];  // {camera, view, colour, blobs, image: ImageCanvas, figures, message}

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

function controlInputs(tile, camera) {
  const controls = Array.isArray(camera.controls) ? camera.controls : [];
  if (controls.length === 0) return null;
  const box = el('div', { class: 'row controls-list' });
  for (const c of controls) {
    const control = typeof c === 'string' ? { name: c } : c;
    if (!control || !control.name) continue;
    const input = el('input', {
      type: 'number', 'data-control': control.name, min: control.min, max: control.max,
      step: control.step, value: control.value ?? control.default ?? '',
    });
    input.addEventListener('change', async () => {
      try {
        await api('POST', '/api/camera/control',
          { camera: tile.camera, name: control.name, value: Number(input.value) });
        say(tile.message, `${control.name} = ${input.value}`);
      } catch (e) {
        say(tile.message, e.message, true);
      }
    });
    box.append(el('label', { text: `${control.name} ` }, input));
  }
  return box;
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
    const node = el('div', { class: 'tile', 'data-camera': camera.index },
      el('div', { class: 'row' }, el('b', { text: `${camera.index}: ${camera.name || 'camera'}` }),
        el('span', { class: 'figures', text: `${camera.width}×${camera.height}` }),
        select, el('label', {}, blobs, ' blobs')),
      canvas, tile.figures, controlInputs(tile, camera), tile.message);
    root.append(node);
    tiles.push(tile);
  }
  if (tiles.length === 0) root.append(el('p', { class: 'hint', text: 'the rig has no camera' }));
  sendWatch();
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
      el('tr', {}, ...['path', 'card', 'driver', 'in rig'].map((h) => el('th', { text: h }))));
    for (const d of devices) {
      table.append(el('tr', {}, el('td', { text: d.path }), el('td', { text: d.card || '' }),
        el('td', { text: d.driver || '' }), el('td', { text: d.in_rig ? 'yes' : 'no' })));
    }
    const note = devices.some((d) => !d.in_rig)
      ? el('p', { class: 'hint', text: 'a device not in the rig is added through the config (source.cameras)' })
      : null;
    target.replaceChildren(table, note || '');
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

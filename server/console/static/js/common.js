// The console's shared page frame (every page imports it): the nav bar, the
// status bar with the daemon's health figures (those of `cvbar-pose stats`),
// the "daemon lost" banner, the WebSocket to /ws with reconnect and backoff,
// the decoding of its binary camera images, and fetch helpers that show the
// daemon's JSON errors. No framework, no build step.
//
// window.cvbar is the test hook (tests/console/browser): {connected, info,
// state (the last state message), images: {"CAM/VIEW": count}}; a page may
// add to it (reconstruction.html: headInScene()).
//
//   import { startPage, watch, api } from './common.js';
//   startPage({ page: 'cameras', onInfo, onState, onImage });
//   watch([{ camera: 0, view: 'image', blobs: true }]);

const PAGES = [
  ['cameras', 'Cameras'],
  ['teach', 'Teach'],
  ['calibration', 'Calibration'],
  ['canvas', 'Canvas'],
  ['reconstruction', 'Reconstruction'],
];

export const cvbar = (window.cvbar = { connected: false, info: null, state: null, images: {} });

// A token in the page's address (?token=...) is also sent on every request
// (the daemon sets a cookie from it as well: either way works).
const pageToken = new URLSearchParams(location.search).get('token');

let socket = null;
let views = [];
let backoffMs = 500;
const handlers = { onInfo: null, onState: null, onImage: null };

// A DOM element: el('div', {class: 'x', text: 'y'}, child, ...).
export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'text') e.textContent = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else if (v !== undefined && v !== null && v !== false) e.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

// A number for display: '—' when absent.
export function fmt(v, digits = 1) {
  return typeof v === 'number' && isFinite(v) ? v.toFixed(digits) : '—';
}

// Where a page's messages go: a line that says what failed, or what came back.
export function say(target, text, isError = false) {
  target.textContent = text;
  target.classList.toggle('error', isError);
  target.classList.toggle('ok', !isError && text !== '');
}

// A request to the daemon; resolves to the parsed JSON (or a Blob for
// images), rejects with Error('STATUS: message') using the {"error"} body.
export async function api(method, path, body) {
  const headers = {};
  if (pageToken) headers.Authorization = `Bearer ${pageToken}`;
  const init = { method, headers, credentials: 'same-origin' };
  if (body !== undefined) {
    headers['Content-Type'] = 'application/json';
    init.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch (e) {
    throw new Error(`${method} ${path}: daemon unreachable`);
  }
  const type = response.headers.get('Content-Type') || '';
  if (!response.ok) {
    let message = response.statusText;
    try {
      const j = await response.json();
      if (j && j.error) message = j.error;
    } catch (e) { /* not JSON: keep the status text */ }
    const err = new Error(`${response.status}: ${message}`);
    err.status = response.status;
    throw err;
  }
  return type.includes('json') ? response.json() : response.blob();
}

// The page's list of watched views (contract: the "watch" message); sent now
// and again after every reconnect.
export function watch(list) {
  views = list;
  sendWatch();
}

function sendWatch() {
  if (socket && socket.readyState === WebSocket.OPEN) {
    socket.send(JSON.stringify({ type: 'watch', views }));
  }
}

// Binary message: uint32 LE header length N, N bytes of JSON, the JPEG.
// Returns {header, jpeg: Blob} or null when malformed.
export function decodeImage(buffer) {
  if (!(buffer instanceof ArrayBuffer) || buffer.byteLength < 4) return null;
  const n = new DataView(buffer).getUint32(0, true);
  if (n === 0 || n > 65536 || 4 + n > buffer.byteLength) return null;
  let header;
  try {
    header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, n)));
  } catch (e) {
    return null;
  }
  if (typeof header !== 'object' || header === null) return null;
  return { header, jpeg: new Blob([buffer.slice(4 + n)], { type: 'image/jpeg' }) };
}

function connect() {
  const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
  const query = pageToken ? `?token=${encodeURIComponent(pageToken)}` : '';
  const ws = new WebSocket(`${scheme}://${location.host}/ws${query}`);
  ws.binaryType = 'arraybuffer';
  socket = ws;
  ws.onopen = () => {
    backoffMs = 500;
    cvbar.connected = true;
    showBanner(null);
    sendWatch();
    if (!cvbar.info) loadInfo();
  };
  ws.onmessage = (event) => {
    if (typeof event.data === 'string') {
      let msg;
      try {
        msg = JSON.parse(event.data);
      } catch (e) {
        return;
      }
      if (msg && msg.type === 'state') {
        cvbar.state = msg;
        updateStatus(msg);
        if (handlers.onState) handlers.onState(msg);
      }
      return;
    }
    const image = decodeImage(event.data);
    if (!image) return;
    const key = `${image.header.camera}/${image.header.view}`;
    cvbar.images[key] = (cvbar.images[key] || 0) + 1;
    if (handlers.onImage) handlers.onImage(image.header, image.jpeg);
  };
  ws.onclose = () => {
    if (socket !== ws) return;
    cvbar.connected = false;
    const wait = backoffMs;
    backoffMs = Math.min(backoffMs * 2, 8000);
    showBanner(`daemon lost — reconnecting in ${(wait / 1000).toFixed(1)} s`);
    setTimeout(connect, wait);
  };
  ws.onerror = () => { /* onclose follows and reconnects */ };
}

async function loadInfo() {
  try {
    const info = await api('GET', '/api/info');
    cvbar.info = info;
    const name = document.getElementById('daemon-name');
    if (name) name.textContent = `${info.name || 'cvbar-trackd'} · ${info.source || ''} · ${info.role || ''}`;
    if (handlers.onInfo) handlers.onInfo(info);
  } catch (e) {
    showBanner(`daemon lost — ${e.message}`);
  }
}

function showBanner(text) {
  const banner = document.getElementById('banner');
  if (!banner) return;
  banner.hidden = text === null;
  if (text !== null) banner.textContent = text;
}

const STAGES = ['motion_ms', 'colour_ms', 'blob_ms', 'correspondence_ms', 'triangulation_ms',
  'objects_ms', 'total_ms'];

function updateStatus(state) {
  const bar = document.getElementById('status');
  if (!bar) return;
  const s = state.stats || {};
  const p = s.pipeline || {};
  const console_ = s.console || {};
  const items = [
    ['rate', `${fmt(s.rate_hz)} Hz`],
    ['latency', `${fmt(s.latency_ms)} ms`],
    ['reprojection', `${fmt(s.reprojection_rms_px, 2)} px`],
    ['clients', `${s.clients ?? '—'} pose · ${console_.clients ?? '—'} console`],
    ['stages', STAGES.map((k) => `${k.replace('_ms', '')} ${fmt(p[k], 2)}`).join(' · ') + ' ms'],
  ];
  bar.replaceChildren(...items.map(([k, v]) =>
    el('span', { class: 'stat', 'data-stat': k }, el('b', { text: `${k} ` }), v)));
}

// Builds the frame (nav, banner, status bar) around the page's <main>,
// loads /api/info and connects. Handlers: onInfo(info), onState(state),
// onImage(header, jpegBlob).
export function startPage({ page, onInfo, onState, onImage }) {
  Object.assign(handlers, { onInfo, onState, onImage });
  const nav = el('nav', {},
    el('span', { class: 'brand', text: 'cvbar' }),
    ...PAGES.map(([file, title]) =>
      el('a', { href: `${file}.html`, class: file === page ? 'current' : null, text: title })),
    el('span', { id: 'daemon-name' }));
  const banner = el('div', { id: 'banner', role: 'alert', text: 'connecting to the daemon…' });
  const status = el('footer', { id: 'status' }, 'no state yet');
  document.body.prepend(nav, banner);
  document.body.append(status);
  connect();
}

// A camera image on a <canvas> at its own pixel size (CSS scales it):
// show() draws the newest JPEG then calls draw(ctx) for overlays;
// toImage() maps a mouse event to image pixels.
export class ImageCanvas {
  constructor(canvas, draw = null) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.draw = draw;
    this.bitmap = null;
    this.pending = false;
  }

  async show(jpeg) {
    if (this.pending) return;  // latest wins: drop while one decodes
    this.pending = true;
    try {
      const bitmap = await createImageBitmap(jpeg);
      if (this.bitmap) this.bitmap.close();
      this.bitmap = bitmap;
      this.redraw();
    } catch (e) {
      /* a truncated JPEG: keep the last image */
    } finally {
      this.pending = false;
    }
  }

  redraw() {
    if (!this.bitmap) return;
    if (this.canvas.width !== this.bitmap.width) this.canvas.width = this.bitmap.width;
    if (this.canvas.height !== this.bitmap.height) this.canvas.height = this.bitmap.height;
    this.ctx.drawImage(this.bitmap, 0, 0);
    if (this.draw) this.draw(this.ctx);
  }

  // Image pixel [x, y] under a mouse event (CSS pixels scaled to the image).
  toImage(event) {
    const r = this.canvas.getBoundingClientRect();
    return [(event.clientX - r.left) * (this.canvas.width / r.width),
      (event.clientY - r.top) * (this.canvas.height / r.height)];
  }
}

// CSS colours of the colour classes (unknown names: grey).
const COLOURS = { red: '#e53935', green: '#43a047', blue: '#1e88e5', yellow: '#fdd835',
  magenta: '#d81b60', cyan: '#00acc1', orange: '#fb8c00', white: '#eeeeee', purple: '#8e24aa' };
export function colourOf(name) {
  return COLOURS[name] || '#9e9e9e';
}

// The line a x + b y + c = 0 clipped to [0,w]x[0,h]: [[x0,y0],[x1,y1]] or null.
export function clipLine(a, b, c, w, h) {
  const pts = [];
  if (Math.abs(b) > 1e-12) {
    for (const x of [0, w]) {
      const y = -(a * x + c) / b;
      if (y >= 0 && y <= h) pts.push([x, y]);
    }
  }
  if (Math.abs(a) > 1e-12) {
    for (const y of [0, h]) {
      const x = -(b * y + c) / a;
      if (x >= 0 && x <= w) pts.push([x, y]);
    }
  }
  return pts.length >= 2 ? [pts[0], pts[pts.length - 1]] : null;
}

// A <select> of the rig's cameras.
export function cameraSelect(info, onchange) {
  const s = el('select', { onchange });
  for (const c of info.cameras || []) {
    s.append(el('option', { value: c.index, text: `${c.index}: ${c.name || 'camera'}` }));
  }
  return s;
}

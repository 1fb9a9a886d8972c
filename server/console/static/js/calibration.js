// The calibration page: a camera's intrinsics calibrated live from board
// views (the daemon's calib desk). Start collects views; state.calib tells
// the hold-still progress, the kept views, the board corners seen now (drawn
// over the live image) and the coverage grid; Run solves, then the report
// image and the figures come, to Accept or Discard. Fields are read
// defensively: any of them may be absent.
import { startPage, watch, api, el, fmt, say, ImageCanvas, cameraSelect } from './common.js';

const $ = (id) => document.getElementById(id);
let camera = 0;
let calib = {};
let reportShownFor = null;

const image = new ImageCanvas($('image'), drawCorners);

function drawCorners(ctx) {
  if (!Array.isArray(calib.corners) || calib.camera !== undefined && calib.camera !== camera) return;
  ctx.fillStyle = calib.board_found ? '#66bb6a' : '#fdd835';
  ctx.strokeStyle = ctx.fillStyle;
  ctx.beginPath();
  calib.corners.forEach((p, i) => {
    if (!Array.isArray(p)) return;
    if (i === 0) ctx.moveTo(p[0], p[1]);
    else ctx.lineTo(p[0], p[1]);
  });
  ctx.lineWidth = 1;
  ctx.stroke();
  for (const p of calib.corners) {
    if (Array.isArray(p)) ctx.fillRect(p[0] - 2, p[1] - 2, 4, 4);
  }
}

function drawCoverage() {
  const c = $('coverage');
  const ctx = c.getContext('2d');
  ctx.fillStyle = '#000';
  ctx.fillRect(0, 0, c.width, c.height);
  const cov = calib.coverage;
  if (!cov || !(cov.cols > 0) || !(cov.rows > 0) || !Array.isArray(cov.cells)) return;
  const w = c.width / cov.cols;
  const h = c.height / cov.rows;
  const max = Math.max(1, ...cov.cells.map((v) => Number(v) || 0));
  for (let r = 0; r < cov.rows; ++r) {
    for (let k = 0; k < cov.cols; ++k) {
      const v = Number(cov.cells[r * cov.cols + k]) || 0;
      ctx.fillStyle = v > 0 ? `rgba(102, 187, 106, ${0.25 + 0.75 * v / max})` : '#222';
      ctx.fillRect(k * w + 1, r * h + 1, w - 2, h - 2);
    }
  }
}

function showResult(result) {
  const section = $('result');
  if (!result || typeof result !== 'object') {
    section.hidden = true;
    reportShownFor = null;
    return;
  }
  section.hidden = false;
  const table = $('result-table');
  const rows = Object.entries(result).filter(([, v]) => typeof v !== 'object' || Array.isArray(v));
  table.replaceChildren(...rows.map(([k, v]) => el('tr', {}, el('th', { text: k }),
    el('td', { text: Array.isArray(v) ? v.map((x) => fmt(x, 4)).join(', ') : (typeof v === 'number' ? fmt(v, 4) : String(v)) }))));
  const key = JSON.stringify(result);
  if (reportShownFor !== key) {
    reportShownFor = key;
    $('report').src = `/api/calib/report.png?t=${Date.now()}`;
  }
}

function onState(state) {
  calib = state.calib && typeof state.calib === 'object' ? state.calib : {};
  const phase = calib.state || 'idle';
  $('calib-state').textContent = phase;
  $('kept').textContent = calib.kept ?? 0;
  $('target').textContent = calib.target ?? '—';
  $('board').textContent = calib.board_found === undefined ? '—' : (calib.board_found ? 'found' : 'not found');
  const needed = Number(calib.still_needed) || 0;
  const still = Number(calib.still_frames) || 0;
  $('still').max = Math.max(1, needed);
  $('still').value = Math.min(still, needed);
  $('still-text').textContent = needed ? `${still} / ${needed} frames` : '';
  const collecting = phase === 'collecting';
  $('run').disabled = !(calib.kept > 0) || phase === 'running' || phase === 'done';
  $('accept').disabled = !calib.result;
  $('discard').disabled = phase === 'idle';
  $('start').disabled = collecting || phase === 'running';
  if (calib.error) say($('message'), `calibration: ${calib.error}`, true);
  showResult(calib.result);
  drawCoverage();
  image.redraw();
}

async function post(path, body, done) {
  try {
    await api('POST', path, body);
    say($('message'), done);
  } catch (e) {
    say($('message'), `${path}: ${e.message}`, true);
  }
}

$('start').addEventListener('click', () =>
  post('/api/calib/start', { camera, views: Number($('views').value) }, 'collecting views: move the board'));
$('run').addEventListener('click', () => post('/api/calib/run', {}, 'solving…'));
$('accept').addEventListener('click', () => post('/api/calib/accept', {}, 'accepted'));
$('discard').addEventListener('click', () => post('/api/calib/discard', {}, 'discarded'));

startPage({
  page: 'calibration',
  onInfo: (info) => {
    const select = cameraSelect(info, () => {
      camera = Number(select.value);
      watch([{ camera, view: 'image', blobs: false }]);
    });
    select.id = 'camera';
    $('camera-slot').replaceChildren(select);
    camera = Number(select.value || 0);
    watch([{ camera, view: 'image', blobs: false }]);
    drawCoverage();
  },
  onState,
  onImage: (header, jpeg) => {
    if (header.camera === camera && header.view === 'image') image.show(jpeg);
  },
});

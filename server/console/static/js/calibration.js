// The calibration page: one camera's intrinsics calibrated live from board
// views (the daemon's calib desk, server/console/calib_desk.h). Start
// collects views; state.calib tells the hold-still progress (still_frames of
// still_needed), the kept views of the target, the last detection's corners
// (drawn over the live image of that camera) and the coverage grid; Run
// solves (enabled once "ready", or with min_views kept), then the report
// image and the figures come, to Accept (the written file is shown) or
// Discard. Fields are read defensively: any of them may be absent.
import { startPage, watch, api, el, fmt, say, ImageCanvas, cameraSelect } from './common.js';

const $ = (id) => document.getElementById(id);
// The desk's calibration.min_views (CameraCalibrationOptions) when the state
// does not say.
const MIN_VIEWS = 5;
// The result's figures, in the order shown: [key, label, digits].
const FIGURES = [
  ['rms_px', 'reprojection RMS (px)', 3], ['fx', 'fx (px)', 2], ['fy', 'fy (px)', 2],
  ['cx', 'cx (px)', 2], ['cy', 'cy (px)', 2], ['uncertainty_px', 'uncertainty, worst (px)', 3],
  ['uncertainty_mean_px', 'uncertainty, mean (px)', 3], ['uncertainty_distance_m', 'at distance (m)', 2],
  ['views', 'views used', 0], ['seconds', 'solve time (s)', 2],
];

let camera = 0;
let calib = {};
let select = null;
let followed = false;   // the page switched to the desk's camera once
let reportFor = null;   // the result the report image was loaded for
let lastError = null;   // the desk's error last shown

const image = new ImageCanvas($('image'), drawCorners);

// The last detection's corners over the live image of that camera, while
// collecting (afterwards they are an old frame's).
function drawCorners(ctx) {
  if (calib.state !== 'collecting' && calib.state !== 'ready') return;
  if (!Array.isArray(calib.corners) || calib.corners.length === 0 || calib.camera !== camera) return;
  const colour = calib.board_found ? '#66bb6a' : '#fdd835';
  ctx.strokeStyle = colour;
  ctx.fillStyle = colour;
  ctx.lineWidth = 1.5;
  ctx.beginPath();
  calib.corners.forEach((p, i) => {
    if (!Array.isArray(p)) return;
    if (i === 0) ctx.moveTo(p[0], p[1]);
    else ctx.lineTo(p[0], p[1]);
  });
  ctx.stroke();
  for (const p of calib.corners) {
    if (!Array.isArray(p)) continue;
    ctx.beginPath();
    ctx.arc(p[0], p[1], 3, 0, 2 * Math.PI);
    ctx.fill();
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
  ctx.font = '11px system-ui, sans-serif';
  ctx.textAlign = 'center';
  ctx.textBaseline = 'middle';
  for (let r = 0; r < cov.rows; ++r) {
    for (let k = 0; k < cov.cols; ++k) {
      const v = Number(cov.cells[r * cov.cols + k]) || 0;
      ctx.fillStyle = v > 0 ? `rgba(102, 187, 106, ${0.25 + 0.75 * v / max})` : '#222';
      ctx.fillRect(k * w + 1, r * h + 1, w - 2, h - 2);
      if (v > 0) {
        ctx.fillStyle = '#000';
        ctx.fillText(String(v), (k + 0.5) * w, (r + 0.5) * h);
      }
    }
  }
}

function showResult() {
  const result = calib.result && typeof calib.result === 'object' ? calib.result : null;
  $('result').hidden = !result;
  if (!result) {
    reportFor = null;
    $('report').removeAttribute('src');
    return;
  }
  $('result-table').replaceChildren(
    ...FIGURES.filter(([k]) => typeof result[k] === 'number').map(([k, label, digits]) =>
      el('tr', {}, el('th', { text: label }), el('td', { 'data-key': k, text: fmt(result[k], digits) }))),
    el('tr', {}, el('th', { text: 'distortion' }), el('td', { 'data-key': 'distortion',
      text: Array.isArray(result.distortion) ? result.distortion.map((x) => fmt(x, 4)).join(', ') : '—' })));
  const rejected = Array.isArray(result.rejected) ? result.rejected : [];
  $('rejected').textContent = rejected.length === 0 ? 'no view rejected'
    : `rejected: ${rejected.map((r) => `${r.name} (${r.reason})`).join('; ')}`;
  $('written').textContent = calib.written || '—';
  const key = `${calib.camera}/${result.seconds}/${result.rms_px}`;
  if (reportFor !== key) {
    reportFor = key;
    $('report').src = `/api/calib/report.png?t=${Date.now()}`;
  }
}

function onState(state) {
  calib = state.calib && typeof state.calib === 'object' ? state.calib : {};
  const phase = calib.state || 'idle';
  if (!followed && select) {
    followed = true;
    if (Number.isInteger(calib.camera) && calib.camera !== camera) {
      select.value = String(calib.camera);  // a calibration already under way: its camera
      selectCamera();
    }
  }
  const kept = Number(calib.kept) || 0;
  const target = Number(calib.target) || 0;
  const needed = Number(calib.still_needed) || 0;
  const still = Number(calib.still_frames) || 0;
  $('calib-state').textContent = phase;
  $('calib-camera').textContent = calib.camera_name ? `${calib.camera}: ${calib.camera_name}` : '—';
  $('board').textContent = calib.board || '—';
  $('board-found').textContent = phase !== 'collecting' ? '' : (calib.board_found ? 'found' : 'not found');
  const f = calib.frames || {};
  $('frames').textContent = `${f.detected ?? 0} searched, ${f.dropped ?? 0} dropped, ${f.bad ?? 0} bad` +
    (typeof calib.detect_ms === 'number' ? ` · ${fmt(calib.detect_ms, 1)} ms` : '');
  $('kept').textContent = String(kept);
  $('target').textContent = target ? String(target) : '—';
  $('kept-bar').max = Math.max(1, target);
  $('kept-bar').value = Math.min(kept, Math.max(1, target));
  $('still').max = Math.max(1, needed);
  $('still').value = Math.min(still, needed);
  $('still-text').textContent = needed ? `${still} / ${needed} frames` : '—';
  const minViews = Number(calib.min_views) || MIN_VIEWS;
  $('run').disabled = !(phase === 'ready' || (phase === 'collecting' && kept >= minViews));
  $('accept').disabled = phase !== 'done';
  $('discard').disabled = phase === 'idle';
  $('start').disabled = phase === 'collecting' || phase === 'ready' || phase === 'calibrating';
  const error = calib.error || null;
  if (error && error !== lastError) say($('message'), `calibration: ${error}`, true);
  lastError = error;
  showResult();
  drawCoverage();
  image.redraw();
}

// A desk action; its answer is the desk's state. Returns it, or null on failure.
async function post(path, body, doing, done) {
  say($('message'), doing);
  try {
    const answer = await api('POST', path, body);
    say($('message'), typeof done === 'function' ? done(answer) : done);
    return answer;
  } catch (e) {
    say($('message'), `${path.replace('/api/', '')}: ${e.message}`, true);
    return null;
  }
}

$('start').addEventListener('click', () =>
  post('/api/calib/start', { camera, views: Number($('views').value) }, 'starting…',
    'collecting views: hold the board still in new poses'));
$('run').addEventListener('click', () => post('/api/calib/run', {}, 'solving…', 'solving…'));
$('accept').addEventListener('click', async () => {
  $('accept').disabled = true;
  await post('/api/calib/accept', {}, 'writing…', (a) => `written to ${a.written}`);
});
$('discard').addEventListener('click', () => post('/api/calib/discard', {}, 'discarding…', 'discarded'));
$('report').addEventListener('error', () => {
  if ($('report').getAttribute('src')) say($('message'), 'calibration report: could not be loaded', true);
});

function selectCamera() {
  camera = Number(select.value || 0);
  watch([{ camera, view: 'image', blobs: false }]);
  image.redraw();
}

startPage({
  page: 'calibration',
  onInfo: (info) => {
    select = cameraSelect(info, selectCamera);
    select.id = 'camera';
    $('camera-slot').replaceChildren(select);
    selectCamera();
    drawCoverage();
  },
  onState,
  onImage: (header, jpeg) => {
    if (header.camera === camera && header.view === 'image') image.show(jpeg);
  },
});

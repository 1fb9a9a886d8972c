// The canvas page: the projector canvas calibration (the daemon's canvas
// desk, server/console/canvas_desk.h). Start runs it (simulated, or on a
// folder of captures filmed by a rig's camera); state.canvas tells its
// stage and step of steps; once done, the usable area and each projector's
// displacement field come as images with their figures, to Accept (the
// write takes a second or two; the written file is shown) or Discard.
import { startPage, api, el, fmt, say } from './common.js';

const $ = (id) => document.getElementById(id);
let shownFor = null;   // the result the images were loaded for
let lastError = '';    // the desk's error last shown
let accepting = false;

function rectText(r, digits, unit) {
  if (!r || typeof r !== 'object') return '—';
  const f = (v) => fmt(typeof v === 'number' ? v + 0 : v, digits).replace(/^-(0\.?0*)$/, '$1');  // no "-0"
  return `${f(r.width)} × ${f(r.height)} ${unit} at (${f(r.x)}, ${f(r.y)})`;
}

// The figures of each projector and its displacement image (loaded once per result).
function showResult(c, key) {
  const areas = Array.isArray(c.projector_areas) ? c.projector_areas : [];
  $('usable-rect').textContent = rectText(c.usable, 3, 'm');
  $('ppm').textContent = typeof c.pixels_per_metre === 'number' ? `${fmt(c.pixels_per_metre, 0)} px/m` : '—';
  $('written').textContent = c.written || '—';
  $('projectors').replaceChildren(
    el('tr', {}, ...['projector', 'frame (px)', 'usable (projector px)', 'valid cells', 'displacement max (px)']
      .map((h) => el('th', { text: h }))),
    ...areas.map((p, i) => el('tr', { 'data-projector': i }, el('td', { text: `${i}: ${p.name ?? ''}` }),
      el('td', { text: `${p.width ?? '—'} × ${p.height ?? '—'}` }), el('td', { text: rectText(p.usable, 0, 'px') }),
      el('td', { text: `${p.valid_cells ?? '—'} / ${p.cells ?? '—'}` }),
      el('td', { text: fmt(p.displacement_max_px, 2) }))));
  if (shownFor === key) return;
  shownFor = key;
  const t = Date.now();
  $('usable').src = `/api/canvas/usable.png?t=${t}`;
  const figures = areas.map((p, i) => el('figure', {},
    el('img', { class: 'displacement', 'data-projector': i, alt: `displacement of projector ${i}`,
      src: `/api/canvas/displacement.png?projector=${i}&t=${t}`, onerror: imageFailed }),
    el('figcaption', { text: `projector ${i} (${p.name ?? ''}): displacement from the best homography ` +
      `(hue: direction, brightness: length up to ${fmt(p.displacement_max_px, 1)} px)` })));
  $('images').replaceChildren($('usable').parentElement, ...figures);
}

function imageFailed(event) {
  say($('message'), `${event.target.alt}: could not be loaded`, true);
}

function onState(state) {
  const c = state.canvas && typeof state.canvas === 'object' ? state.canvas : {};
  const phase = c.state || 'idle';
  const steps = Number(c.steps) || 0;
  const step = Number(c.step) || 0;
  $('canvas-state').textContent = phase;
  $('source').textContent = c.source || '—';
  $('stage').textContent = c.stage || '—';
  $('step').textContent = steps ? String(step) : '—';
  $('steps').textContent = steps ? String(steps) : '—';
  $('seconds').textContent = typeof c.seconds === 'number' && phase !== 'idle' ? `${fmt(c.seconds, 1)} s` : '—';
  $('bar').max = Math.max(1, steps);
  $('bar').value = phase === 'done' ? Math.max(1, steps) : Math.min(step, Math.max(1, steps));
  $('start').disabled = phase === 'running' || accepting;
  $('accept').disabled = phase !== 'done' || accepting;
  $('discard').disabled = phase === 'idle' || accepting;
  const error = c.error || '';
  if (error && error !== lastError) say($('message'), `canvas calibration: ${error}`, true);
  lastError = error;
  const done = phase === 'done' && Array.isArray(c.projector_areas);
  $('results').hidden = !done;
  if (done) showResult(c, `${c.source}/${c.seconds}`);
  else shownFor = null;
}

// A desk action; its answer is the desk's state.
async function post(path, body, doing, done) {
  say($('message'), doing);
  try {
    const answer = await api('POST', path, body);
    say($('message'), typeof done === 'function' ? done(answer) : done);
  } catch (e) {
    say($('message'), `${path.replace('/api/', '')}: ${e.message}`, true);
  }
}

$('start').addEventListener('click', () => {
  const folder = $('folder').value.trim();
  const body = folder ? { folder, camera_rig: $('camera-rig').value.trim() } : {};
  post('/api/canvas/start', body, 'starting…', folder ? `calibrating from ${folder}` : 'calibrating the simulated canvas');
});
$('accept').addEventListener('click', async () => {
  accepting = true;
  $('accept').disabled = true;
  await post('/api/canvas/accept', {}, 'writing the canvas file…', (a) => `written to ${a.written || $('written').textContent}`);
  accepting = false;
});
$('discard').addEventListener('click', () => post('/api/canvas/discard', {}, 'discarding…', 'discarded'));
$('usable').addEventListener('error', (e) => { if ($('usable').getAttribute('src')) imageFailed(e); });

startPage({ page: 'canvas', onState });

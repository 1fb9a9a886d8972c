// The canvas page: the canvas calibration (the daemon's canvas desk). Start
// runs it; state.canvas tells its phase and step (and an error); once done,
// the usable-area image and each projector's displacement image are shown.
import { startPage, api, el, say } from './common.js';

const $ = (id) => document.getElementById(id);
let shownFor = null;  // the result the images were loaded for

function projectorCount(canvas) {
  const n = canvas.projectors ?? (canvas.result && canvas.result.projectors);
  if (Array.isArray(n)) return n.length;
  return Number.isInteger(n) && n > 0 ? n : 1;
}

function showImages(force = false) {
  const p = Number($('projector').value) || 0;
  const key = `${shownFor}/${p}`;
  if (!force && $('displacement').dataset.key === key) return;
  const t = Date.now();
  $('usable').src = `/api/canvas/usable.png?t=${t}`;
  $('displacement').src = `/api/canvas/displacement.png?projector=${p}&t=${t}`;
  $('displacement').dataset.key = key;
}

function onState(state) {
  const c = state.canvas && typeof state.canvas === 'object' ? state.canvas : {};
  const phase = c.state || 'idle';
  $('canvas-state').textContent = phase;
  $('step').textContent = c.step ?? '—';
  $('steps').textContent = c.steps ?? '—';
  $('bar').max = Math.max(1, Number(c.steps) || 1);
  $('bar').value = Number(c.step) || 0;
  $('error').textContent = c.error ? `canvas calibration: ${c.error}` : '';
  $('start').disabled = phase === 'running';
  const n = projectorCount(c);
  const select = $('projector');
  if (select.options.length !== n) {
    select.replaceChildren(...Array.from({ length: n }, (_, i) => el('option', { value: i, text: String(i) })));
  }
  const done = phase === 'done' || (c.result && phase !== 'running');
  $('results').hidden = !done;
  if (done) {
    const key = JSON.stringify(c.result ?? c.step ?? phase);
    if (shownFor !== key) {
      shownFor = key;
      showImages(true);
    }
  } else {
    shownFor = null;
  }
}

$('start').addEventListener('click', async () => {
  try {
    await api('POST', '/api/canvas/start', {});
    say($('message'), 'canvas calibration started');
  } catch (e) {
    say($('message'), `start: ${e.message}`, true);
  }
});
$('projector').addEventListener('change', () => showImages());

startPage({ page: 'canvas', onState });

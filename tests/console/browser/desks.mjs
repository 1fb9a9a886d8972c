// The browser test's calibration desk checks, on the synthetic "board" scene
// (a chessboard waved through poses, held still in each): the Camera
// calibration page collects camera 0's views from the live frames (the
// hold-still progress, the corners over the image), runs, shows the report
// and the figures and accepts (the camera file is written beside the
// config); the Canvas calibration page runs the simulated canvas with
// progress, shows the usable area and every projector's displacement, and
// accepts (canvas.yml). No console error on either page throughout.
import fs from 'node:fs';
import path from 'node:path';
import { T, assert, check, controlContext, shot, waitFor } from './harness.mjs';

// The board holds a pose 1.4 s of scene time; 6 views take ~8 s on an idle
// machine, far more on CI's shared cores.
const LONG = 4 * T;

// Reads a [data-key] figure of the calibration's result table.
function figure(page, key) {
  return page.evaluate((k) => Number(document.querySelector(`#result-table td[data-key="${k}"]`).textContent), key);
}

// After Accept: the file the answer names ("written to PATH") and the
// state's "written" shown, the same.
async function acceptedFile(page) {
  await waitFor(page, 'the accept answer on the page', () => {
    const m = document.getElementById('message').textContent;
    return /^written to \S/.test(m) && m === `written to ${document.getElementById('written').textContent}`;
  });
  return page.textContent('#written');
}

export async function withBoardDaemon(browser, daemon, run) {
  const { control, open } = await controlContext(browser, daemon, run);

  await check('calibration: 6 board views kept from the live frames, solved, accepted', async () => {
    const { page, w } = await open('calibration');
    await waitFor(page, 'camera images', () => (window.cvbar.images['0/image'] || 0) >= 2);
    await page.fill('#views', '6');
    await page.click('#start');
    await waitFor(page, 'collecting', () => document.getElementById('calib-state').textContent === 'collecting');
    // While collecting: the hold-still bar moves, and the corners of a
    // found board are drawn over the live image (the fill of the corner
    // dot, #66bb6a, at the first corner's pixel).
    await page.evaluate(() => { window.seen = { still: 0, corners: false }; });
    await waitFor(page, '6 views kept on the page', () => {
      const seen = window.seen;
      seen.still = Math.max(seen.still, Number(document.getElementById('still').value) || 0);
      const c = window.cvbar.state && window.cvbar.state.calib;
      if (!seen.corners && c && c.board_found && c.camera === 0 && c.corners.length > 0) {
        const canvas = document.getElementById('image');
        const [x, y] = c.corners[0];
        const [r, g, b] = canvas.getContext('2d').getImageData(Math.round(x), Math.round(y), 1, 1).data;
        seen.corners = Math.abs(r - 0x66) < 24 && Math.abs(g - 0xbb) < 24 && Math.abs(b - 0x6a) < 24;
      }
      return document.getElementById('kept').textContent === '6';
    }, null, LONG);
    const seen = await page.evaluate(() => window.seen);
    assert(seen.still > 0, 'the hold-still progress never moved');
    assert(seen.corners, 'no board corners drawn over the live image');
    assert(await page.textContent('#target') === '6', 'target not shown');
    assert(await page.textContent('#calib-state') === 'ready', `state ${await page.textContent('#calib-state')}`);
    const cells = await page.evaluate(() => window.cvbar.state.calib.coverage.cells.filter((n) => n > 0).length);
    assert(cells > 4, `coverage: ${cells} cells`);
    await waitFor(page, 'Run enabled', () => !document.getElementById('run').disabled);
    await page.click('#run');
    await waitFor(page, 'the report image', () => {
      const img = document.getElementById('report');
      return !document.getElementById('result').hidden && img.complete && img.naturalWidth > 0;
    }, null, LONG);
    // The synthetic camera: fx = fy = 600, principal point (319.5, 239.5).
    const fx = await figure(page, 'fx');
    const cx = await figure(page, 'cx');
    const rms = await figure(page, 'rms_px');
    const uncertainty = await figure(page, 'uncertainty_px');
    assert(Math.abs(fx - 600) < 12, `fx ${fx}`);
    assert(Math.abs(cx - 319.5) < 8, `cx ${cx}`);
    assert(rms > 0 && rms < 0.5, `rms ${rms} px`);
    assert(uncertainty > 0 && Number.isFinite(uncertainty), `uncertainty ${uncertainty} px`);
    await waitFor(page, 'Accept enabled', () => !document.getElementById('accept').disabled);
    await page.click('#accept');
    const written = await acceptedFile(page);
    assert(fs.existsSync(written), `${written} does not exist`);
    assert(path.resolve(path.dirname(written)) === path.resolve(run.dir), `${written}: not beside the config`);
    await shot(page, 'calibration-done');
    w.expectNone();
    await page.close();
  });

  await check('canvas: the simulated canvas runs with progress, shows its images, is accepted', async () => {
    const { page, w } = await open('canvas');
    await page.click('#start');
    // Every value the progress bar took until done: it grows, never back.
    await page.evaluate(() => { window.steps = []; });
    await waitFor(page, 'the canvas calibration done', () => {
      const bar = document.getElementById('bar');
      const s = window.steps;
      if (document.getElementById('canvas-state').textContent === 'running' && s[s.length - 1] !== bar.value) {
        s.push(bar.value);
      }
      return document.getElementById('canvas-state').textContent === 'done';
    }, null, LONG);
    const steps = await page.evaluate(() => window.steps);
    assert(steps.filter((v) => v > 0).length >= 2, `progress values seen: ${steps}`);
    assert(steps.every((v, i) => i === 0 || v >= steps[i - 1]), `progress went back: ${steps}`);
    assert(await page.textContent('#step') === await page.textContent('#steps'), 'done before the last step');
    await waitFor(page, 'the usable area and displacement images', () => {
      const images = [document.getElementById('usable'), ...document.querySelectorAll('img.displacement')];
      return images.length === 3 && images.every((i) => i.complete && i.naturalWidth > 0);
    });
    await waitFor(page, 'Accept enabled', () => !document.getElementById('accept').disabled);
    await page.click('#accept');
    const written = await acceptedFile(page);
    assert(path.resolve(written) === path.join(path.resolve(run.dir), 'canvas.yml'), `written: ${written}`);
    assert(fs.existsSync(written), `${written} does not exist`);
    await shot(page, 'canvas-done');
    w.expectNone();
    await page.close();
  });

  await control.close();
}

// The operator console in a real browser (ctest console/browser): Debian's
// chromium, headless, driven by playwright-core (build/console-browser-npm)
// against a real cvbar-trackd on the synthetic rig with the console on.
//
// Checks: every page loads with no console error and no page error; the
// camera image updates; the colour mask view comes when asked; a click on a
// marker teaches its colour (the daemon's config file and /api/info change);
// a read token cannot teach (403, shown on the page); the reconstruction's
// head mesh, read from the three.js scene graph, lies within 1 cm of the
// synthetic truth of the state that placed it; a click on a blob draws
// epipolar lines; on the moving rig, a teach saves the box the preview
// fitted; on the "board" scene, a camera calibrated from the live frames and
// the simulated canvas calibration, each accepted (desks.mjs). Screenshots
// of every page go to --artefacts/<page>.png (calibration-done.png and
// canvas-done.png: the finished desks).
// No chromium is a failure, not a skip.
//
//   node console_browser_test.mjs --trackd build/bin/cvbar-trackd \
//     --npm build/console-browser-npm --root build/console \
//     --artefacts build/test-artefacts/console
//   node console_browser_test.mjs --url http://127.0.0.1:8000/ ...   (no daemon:
//     the pages load and show the "daemon lost" banner)
import { createRequire } from 'node:module';
import fs from 'node:fs';
import path from 'node:path';
import { Daemon, makeRunDir, markerLine } from './daemon.mjs';
import { withBoardDaemon } from './desks.mjs';
import { T, args, assert, check, connected, controlContext, counts, shot, waitFor, watchErrors } from './harness.mjs';

const chromiumPath = args.chromium || '/usr/bin/chromium';

const PAGES = ['cameras', 'teach', 'calibration', 'canvas', 'reconstruction'];

// A blob of camera `camera` whose colour class is a marker's, in CSS pixels
// of the canvas that shows it: {x, y, colour, marker}.
async function markerBlob(page, selector, camera) {
  await page.waitForFunction((cam) => {
    const s = window.cvbar.state;
    return s && Array.isArray(s.blobs) && Array.isArray(s.blobs[cam]) && s.blobs[cam].length > 0;
  }, camera, { timeout: T });
  return page.evaluate(([sel, cam]) => {
    const info = window.cvbar.info;
    const canvas = document.querySelector(sel);
    const r = canvas.getBoundingClientRect();
    const c = info.cameras.find((k) => k.index === cam);
    for (const b of window.cvbar.state.blobs[cam]) {
      const marker = info.markers.find((m) => m.colour === b.colour);
      if (!marker || b.area < 12) continue;
      return { x: r.left + (b.x + 0.5) * r.width / c.width, y: r.top + (b.y + 0.5) * r.height / c.height,
        colour: b.colour, marker: marker.name, blob: b };
    }
    return null;
  }, [selector, camera]);
}

async function withoutDaemon(browser, base) {
  for (const name of PAGES) {
    await check(`${name} loads without the daemon and shows the banner`, async () => {
      const page = await browser.newPage();
      const w = watchErrors(page);
      await page.goto(`${base}${name}.html`, { timeout: T });
      await page.waitForFunction(() => {
        const b = document.getElementById('banner');
        return b && !b.hidden && /daemon lost/.test(b.textContent);
      }, null, { timeout: T });
      await shot(page, `${name}-no-daemon`);
      // The browser itself logs the refused connections; no script error is allowed.
      w.expectNone([/WebSocket connection/, /Failed to load resource/, /ERR_CONNECTION_REFUSED/]);
      await page.close();
    });
  }
}

async function withDaemon(browser, daemon, run) {
  const { control, open } = await controlContext(browser, daemon, run);

  await check('cameras: the image updates and the colour mask view comes', async () => {
    const { page, w } = await open('cameras');
    await page.waitForFunction(() => (window.cvbar.images['0/image'] || 0) >= 2, null, { timeout: T });
    const n = await page.evaluate(() => window.cvbar.images['0/image']);
    await page.waitForFunction((k) => window.cvbar.images['0/image'] >= k + 3, n, { timeout: T });
    await page.selectOption('.tile[data-camera="0"] select[data-role="view"]', 'colour:all');
    await page.waitForFunction(() => (window.cvbar.images['0/colour'] || 0) >= 2, null, { timeout: T });
    await page.check('.tile[data-camera="0"] input[data-role="blobs"]');
    await page.waitForTimeout(1000);
    await shot(page, 'cameras');
    w.expectNone();
    await page.close();
  });

  await check('reconstruction: the head in the scene is within 1 cm of the truth', async () => {
    const { page, w } = await open('reconstruction');
    await page.waitForFunction(() => window.cvbar.headState && window.cvbar.headState.truth &&
      window.cvbar.headInScene(), null, { timeout: T });
    // Read the scene and the state that placed it in one step; a few tries
    // while the filter settles from its start.
    let worst = null;
    for (let i = 0; i < 20; ++i) {
      const r = await page.evaluate(() => {
        const s = window.cvbar.headState;
        return { p: window.cvbar.headInScene(), seq: s.seq, truth: s.truth.head.position };
      });
      const d = Math.hypot(r.p[0] - r.truth[0], r.p[1] - r.truth[1], r.p[2] - r.truth[2]);
      worst = { ...r, d };
      if (d < 0.01) break;
      await page.waitForTimeout(500);
    }
    assert(worst.d < 0.01, `head at ${worst.p.map((v) => v.toFixed(4))}, truth ${worst.truth.map((v) => v.toFixed(4))} ` +
      `(seq ${worst.seq}): ${(worst.d * 100).toFixed(2)} cm`);
    w.expectNone();
    await page.close();
  });

  await check('reconstruction: a click on a blob draws epipolar lines', async () => {
    const { page, w } = await open('reconstruction');
    await page.waitForFunction(() => (window.cvbar.images['0/image'] || 0) >= 2, null, { timeout: T });
    const b = await markerBlob(page, '#tiles canvas[data-camera="0"]', 0);
    assert(b, 'no marker blob in camera 0');
    await page.mouse.click(b.x, b.y);
    await page.waitForFunction(() => /epipolar lines/.test(document.getElementById('message').textContent) ||
      document.getElementById('message').classList.contains('error'), null, { timeout: T });
    const text = await page.textContent('#message');
    assert(/[1-9]\d* epipolar lines/.test(text), text);
    await page.waitForTimeout(1500);
    await shot(page, 'reconstruction');
    w.expectNone();
    await page.close();
  });

  for (const name of ['calibration', 'canvas', 'index']) {
    await check(`${name} loads with no console error`, async () => {
      const { page, w } = await open(name);
      await page.waitForTimeout(1500);
      await shot(page, name);
      w.expectNone();
      await page.close();
    });
  }

  // Last on this daemon: it may teach the moving head's colour a box fitted
  // off the marker's edge.
  await check('teach (moving marker): the previewed box is saved (200)', async () => {
    const { page, w } = await open('teach');
    await waitFor(page, 'camera images', () => (window.cvbar.images['0/image'] || 0) >= 2);
    // The preview fits the newest frame: when the marker has left the 7x7
    // box since the state placed its blob, the fit fails (shown as an
    // error line); click the blob again where it is now.
    let b = null;
    let box = null;
    let refused = 0;
    for (let i = 0; i < 8 && !box; ++i) {
      b = await markerBlob(page, '#image', 0);
      assert(b, 'no marker blob in camera 0');
      const preview = page.waitForResponse((r) => r.url().endsWith('/api/teach/preview'), { timeout: T });
      await page.mouse.click(b.x, b.y);
      const r = await preview;
      if (r.ok()) box = await r.json();
      else refused++;
    }
    assert(box, `no preview fitted in ${refused} clicks`);
    await waitFor(page, 'the fitted box', () => !document.getElementById('save').disabled);
    await page.selectOption('#marker', b.marker);
    const answer = page.waitForResponse((r) => r.url().endsWith('/api/teach') && r.request().method() === 'POST',
      { timeout: T });
    await page.click('#save');
    const r = await answer;
    assert(r.status() === 200, `POST /api/teach: ${r.status()} ${await r.text()}`);
    const taught = await r.json();
    for (const k of ['hue_min', 'hue_max', 'sat_min', 'val_min']) {
      assert(Math.abs(box[k] - taught[k]) < 1e-6, `taught ${k} ${taught[k]} is not the previewed ${box[k]}`);
    }
    await waitFor(page, 'the teach answer on the page', () => /saved/.test(document.getElementById('message').textContent));
    await shot(page, 'teach-moving');
    w.expectNone(refused ? [/status of 4\d\d/] : []);  // the refused fits, logged by the browser
    await page.close();
  });
  await control.close();
}

// The teach checks on the "static" scenario (a red ball that holds still),
// where the click's box is the marker's in every frame: the config's line
// changes; a read token cannot teach.
async function withStillDaemon(browser, daemon, run) {
  const { control, open } = await controlContext(browser, daemon, run);

  await check('teach: a click on a marker teaches its colour to the config', async () => {
    const { page, w } = await open('teach');
    await page.waitForFunction(() => (window.cvbar.images['0/image'] || 0) >= 2, null, { timeout: T });
    const b = await markerBlob(page, '#image', 0);
    assert(b, 'no marker blob in camera 0');
    const before = markerLine(run.config, b.marker);
    await page.mouse.click(b.x, b.y);
    await waitFor(page, 'the fitted box', () => !document.getElementById('save').disabled);
    assert((await page.textContent('#hue_min')) !== '—', 'no fitted box shown');
    await waitFor(page, 'preview images', () => (window.cvbar.images['0/preview'] || 0) >= 2);
    await page.selectOption('#marker', b.marker);
    const answer = page.waitForResponse((r) => r.url().endsWith('/api/teach') && r.request().method() === 'POST',
      { timeout: T });
    await page.click('#save');
    const taught = await (await answer).json();
    await waitFor(page, 'the teach answer on the page', () => /saved/.test(document.getElementById('message').textContent));
    const after = markerLine(run.config, b.marker);
    assert(after !== before, `the config's ${b.marker} did not change: ${after}`);
    const info = await daemon.get('/api/info');
    const m = info.markers.find((k) => k.name === b.marker);
    for (const k of ['hue_min', 'hue_max', 'sat_min', 'val_min']) {
      assert(Math.abs(m[k] - taught[k]) < 1e-6, `/api/info ${b.marker}.${k} ${m[k]} != taught ${taught[k]}`);
    }
    await shot(page, 'teach');
    w.expectNone();
    await page.close();
  });

  await control.close();

  await check('teach: a read token cannot teach (403 shown)', async () => {
    const ctx = await browser.newContext({ viewport: { width: 1400, height: 1000 } });
    const page = await ctx.newPage();
    const w = watchErrors(page);
    await page.goto(`${daemon.url}teach.html?token=${run.read}`, { timeout: T });
    await page.waitForFunction(connected, null, { timeout: T });
    await page.waitForFunction(() => (window.cvbar.images['0/image'] || 0) >= 1, null, { timeout: T });
    const b = await markerBlob(page, '#image', 0);
    assert(b, 'no marker blob in camera 0');
    await page.mouse.click(b.x, b.y);
    await page.waitForFunction(() => !document.getElementById('save').disabled, null, { timeout: T });
    await page.click('#save');
    await page.waitForFunction(() => document.getElementById('message').classList.contains('error'), null,
      { timeout: T });
    const text = await page.textContent('#message');
    assert(/403/.test(text), `message: ${text}`);
    await shot(page, 'teach-read-token');
    w.expectNone([/status of 403/]);  // the browser logs the refused request itself
    await ctx.close();
  });
}

async function main() {
  await check('chromium is installed', async () => {
    assert(fs.existsSync(chromiumPath), `${chromiumPath} missing: scripts/setup installs chromium`);
  });
  if (counts.failed) return;
  const require = createRequire(path.join(path.resolve(args.npm || '.'), 'package.json'));
  const { chromium } = require('playwright-core');
  const browser = await chromium.launch({
    executablePath: chromiumPath, headless: true, timeout: T,
    args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  });
  try {
    if (args.url) {
      await withoutDaemon(browser, args.url.endsWith('/') ? args.url : `${args.url}/`);
    } else {
      for (const [scenario, checks] of [['default', withDaemon], ['static', withStillDaemon],
        ['board', withBoardDaemon]]) {
        const run = makeRunDir(args.trackd, scenario);
        const daemon = new Daemon(args.trackd, run, args.root);
        try {
          await daemon.start(T);
          await checks(browser, daemon, run);
          await check(`the daemon (${scenario}) is still running`, async () => assert(daemon.alive(), daemon.tail()));
        } finally {
          await daemon.stop();
          fs.rmSync(run.dir, { recursive: true, force: true });
        }
      }
    }
  } finally {
    await browser.close();
  }
}

main().catch((e) => {
  counts.failed++;
  console.log(`FAIL harness: ${e && e.stack ? e.stack : e}`);
}).finally(() => {
  console.log(`${counts.passed} passed, ${counts.failed} failed`);
  process.exit(counts.failed ? 1 : 0);
});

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
// epipolar lines. Screenshots of every page go to --artefacts/<page>.png.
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

const args = {};
for (let i = 2; i < process.argv.length; i += 2) args[process.argv[i].replace(/^--/, '')] = process.argv[i + 1];
const chromiumPath = args.chromium || '/usr/bin/chromium';
const artefacts = path.resolve(args.artefacts || 'test-artefacts/console');
const T = 60000;  // generous: CI has two slow cores shared with other tests

let passed = 0;
let failed = 0;
async function check(name, fn) {
  try {
    await fn();
    passed++;
    console.log(`ok   ${name}`);
  } catch (e) {
    failed++;
    console.log(`FAIL ${name}: ${e && e.message ? e.message.split('\n')[0] : e}`);
  }
}
function assert(cond, message) {
  if (!cond) throw new Error(message);
}

// Console errors and page errors of a page; `allow` lists expected ones.
function watchErrors(page) {
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => errors.push(`pageerror: ${e.message}`));
  return {
    errors,
    expectNone(allow = []) {
      const left = errors.filter((e) => !allow.some((re) => re.test(e)));
      assert(left.length === 0, left.join(' | '));
    },
  };
}

const PAGES = ['cameras', 'teach', 'calibration', 'canvas', 'reconstruction'];

async function shot(page, name) {
  fs.mkdirSync(artefacts, { recursive: true });
  await page.screenshot({ path: path.join(artefacts, `${name}.png`), fullPage: true });
}

const connected = () => window.cvbar && window.cvbar.connected && window.cvbar.info && window.cvbar.state;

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
  const control = await browser.newContext({ viewport: { width: 1400, height: 1000 } });
  const base = daemon.url;
  const open = async (name, token = run.control) => {
    const page = await control.newPage();
    const w = watchErrors(page);
    await page.goto(`${base}${name}.html?token=${token}`, { timeout: T });
    await page.waitForFunction(connected, null, { timeout: T });
    return { page, w };
  };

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

  await check('teach: a click on a marker teaches its colour to the config', async () => {
    const { page, w } = await open('teach');
    await page.waitForFunction(() => (window.cvbar.images['0/image'] || 0) >= 2, null, { timeout: T });
    const b = await markerBlob(page, '#image', 0);
    assert(b, 'no marker blob in camera 0');
    const before = markerLine(run.config, b.marker);
    await page.mouse.click(b.x, b.y);
    await page.waitForFunction(() => !document.getElementById('save').disabled, null, { timeout: T });
    assert((await page.textContent('#hue_min')) !== '—', 'no fitted box shown');
    await page.waitForFunction(() => (window.cvbar.images['0/preview'] || 0) >= 2, null, { timeout: T });
    await page.selectOption('#marker', b.marker);
    const answer = page.waitForResponse((r) => r.url().endsWith('/api/teach') && r.request().method() === 'POST',
      { timeout: T });
    await page.click('#save');
    const taught = await (await answer).json();
    await page.waitForFunction(() => /saved/.test(document.getElementById('message').textContent), null, { timeout: T });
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

  for (const name of ['calibration', 'canvas', 'index']) {
    await check(`${name} loads with no console error`, async () => {
      const { page, w } = await open(name);
      await page.waitForTimeout(1500);
      await shot(page, name);
      w.expectNone();
      await page.close();
    });
  }
  await control.close();

  await check('teach: a read token cannot teach (403 shown)', async () => {
    const ctx = await browser.newContext({ viewport: { width: 1400, height: 1000 } });
    const page = await ctx.newPage();
    const w = watchErrors(page);
    await page.goto(`${base}teach.html?token=${run.read}`, { timeout: T });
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
  if (failed) return;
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
      const run = makeRunDir(args.trackd);
      const daemon = new Daemon(args.trackd, run, args.root);
      try {
        await daemon.start(T);
        await withDaemon(browser, daemon, run);
        await check('the daemon is still running', async () => assert(daemon.alive(), daemon.tail()));
      } finally {
        await daemon.stop();
        fs.rmSync(run.dir, { recursive: true, force: true });
      }
    }
  } finally {
    await browser.close();
  }
}

main().catch((e) => {
  failed++;
  console.log(`FAIL harness: ${e && e.stack ? e.stack : e}`);
}).finally(() => {
  console.log(`${passed} passed, ${failed} failed`);
  process.exit(failed ? 1 : 0);
});

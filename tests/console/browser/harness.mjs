// The browser test's harness (console_browser_test.mjs and the check files
// beside it): the command line, named checks that count passes and
// failures, waits that say what they awaited, the pages' console and page
// errors, screenshots, and a browser context holding a token's cookie.
import fs from 'node:fs';
import path from 'node:path';

// --trackd, --npm, --root, --artefacts, --chromium, --url, --only (a regex
// of check names, while debugging).
export const args = {};
for (let i = 2; i < process.argv.length; i += 2) args[process.argv[i].replace(/^--/, '')] = process.argv[i + 1];
export const artefacts = path.resolve(args.artefacts || 'test-artefacts/console');
export const T = 60000;  // generous: CI has two slow cores shared with other tests

export const counts = { passed: 0, failed: 0 };
export async function check(name, fn) {
  if (args.only && !new RegExp(args.only).test(name)) return;
  const start = Date.now();
  try {
    await fn();
    counts.passed++;
    console.log(`ok   ${name} (${((Date.now() - start) / 1000).toFixed(1)} s)`);
  } catch (e) {
    counts.failed++;
    console.log(`FAIL ${name}: ${e && e.message ? e.message.split('\n')[0] : e}`);
  }
}
export function assert(cond, message) {
  if (!cond) throw new Error(message);
}

// Console errors and page errors of a page; `allow` lists expected ones.
export function watchErrors(page) {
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

// page.waitForFunction, failing with what was awaited and the page's message line.
export async function waitFor(page, what, fn, arg, timeout = T) {
  try {
    await page.waitForFunction(fn, arg, { timeout });
  } catch (e) {
    const message = await page.evaluate(() => {
      const m = document.getElementById('message');
      return m ? m.textContent : '';
    }).catch(() => '');
    throw new Error(`waiting for ${what}: ${e.message.split('\n')[0]}; the page says '${message}'`);
  }
}

// The whole page: the viewport grown to it for the picture, so that the
// sticky status bar lies at its foot, not across its middle.
export async function shot(page, name) {
  fs.mkdirSync(artefacts, { recursive: true });
  const viewport = page.viewportSize();
  const height = await page.evaluate(() => document.documentElement.scrollHeight);
  if (viewport && height > viewport.height) {
    await page.setViewportSize({ width: viewport.width, height });
    await page.waitForTimeout(300);  // the pages lay out again (the 3D view resizes)
  }
  await page.screenshot({ path: path.join(artefacts, `${name}.png`), fullPage: true });
  if (viewport && height > viewport.height) await page.setViewportSize(viewport);
}

export const connected = () => window.cvbar && window.cvbar.connected && window.cvbar.info && window.cvbar.state;

// A browser context holding the control token's cookie; open(page) loads
// NAME.html and waits for the daemon's info and first state.
export async function controlContext(browser, daemon, run) {
  const control = await browser.newContext({ viewport: { width: 1400, height: 1000 } });
  const open = async (name, token = run.control) => {
    const page = await control.newPage();
    const w = watchErrors(page);
    await page.goto(`${daemon.url}${name}.html?token=${token}`, { timeout: T });
    await page.waitForFunction(connected, null, { timeout: T });
    return { page, w };
  };
  return { control, open };
}

// Downscales screenshots for the docs (scripts/console-screenshots) in
// Debian's chromium, the browser test's own (no image library needed): each
// PNG is drawn WIDTH pixels wide (smoothing "high"), and while its PNG is
// larger than --max-bytes its channels are rounded to coarser steps (2, 4,
// 8 levels apart...), which the PNG compressor rewards.
//
//   node downscale.mjs --npm build/console-browser-npm --out DIR [--width 1000]
//     [--max-bytes 153600] IN.png[:NAME.png] ...
import { createRequire } from 'node:module';
import fs from 'node:fs';
import path from 'node:path';

const opts = { width: '1000', 'max-bytes': '153600', chromium: '/usr/bin/chromium' };
const inputs = [];
for (let i = 2; i < process.argv.length; ++i) {
  const a = process.argv[i];
  if (a.startsWith('--')) opts[a.slice(2)] = process.argv[++i];
  else inputs.push(a);
}
if (!opts.npm || !opts.out || inputs.length === 0) {
  console.error('usage: node downscale.mjs --npm DIR --out DIR [--width W] [--max-bytes N] IN.png[:NAME.png] ...');
  process.exit(2);
}
const width = Number(opts.width);
const maxBytes = Number(opts['max-bytes']);
const require = createRequire(path.join(path.resolve(opts.npm), 'package.json'));
const { chromium } = require('playwright-core');

// In the page: the data URL drawn `w` wide, channels rounded to `step`, as PNG bytes (base64).
async function draw([dataUrl, w, step]) {
  const img = new Image();
  img.src = dataUrl;
  await img.decode();
  const scale = Math.min(1, w / img.naturalWidth);
  const c = document.createElement('canvas');
  c.width = Math.round(img.naturalWidth * scale);
  c.height = Math.round(img.naturalHeight * scale);
  const ctx = c.getContext('2d');
  ctx.imageSmoothingQuality = 'high';
  ctx.drawImage(img, 0, 0, c.width, c.height);
  if (step > 1) {
    const data = ctx.getImageData(0, 0, c.width, c.height);
    const d = data.data;
    for (let i = 0; i < d.length; ++i) {
      if (i % 4 !== 3) d[i] = Math.min(255, Math.round(d[i] / step) * step);
    }
    ctx.putImageData(data, 0, 0);
  }
  return c.toDataURL('image/png').split(',')[1];
}

const browser = await chromium.launch({ executablePath: opts.chromium, headless: true, args: ['--no-sandbox'] });
let failed = 0;
try {
  const page = await browser.newPage();
  fs.mkdirSync(opts.out, { recursive: true });
  for (const input of inputs) {
    const [from, name] = input.split(':');
    const out = path.join(opts.out, name || path.basename(from));
    if (!fs.existsSync(from)) {
      console.error(`downscale: ${from}: no such file`);
      failed++;
      continue;
    }
    const url = `data:image/png;base64,${fs.readFileSync(from).toString('base64')}`;
    let png = null;
    let step = 1;
    for (; step <= 32; step *= 2) {
      png = Buffer.from(await page.evaluate(draw, [url, width, step]), 'base64');
      if (png.length <= maxBytes) break;
    }
    fs.writeFileSync(out, png);
    const note = png.length > maxBytes ? ` (over ${maxBytes} bytes even at step 32)` : '';
    console.log(`${out}: ${(png.length / 1024).toFixed(0)} KiB, channel step ${Math.min(step, 32)}${note}`);
    if (note) failed++;
  }
} finally {
  await browser.close();
}
process.exit(failed ? 1 : 0);

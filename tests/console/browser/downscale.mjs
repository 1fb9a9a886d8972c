// Downscales screenshots for the docs (scripts/console-screenshots) with no
// image library: Debian's chromium (the browser test's own) draws each PNG
// --width pixels wide (smoothing "high") and hands back its pixels; they are
// reduced to a palette by median cut (256 colours, then fewer while the file
// is over --max-bytes) and written as an indexed PNG (node's zlib).
//
//   node downscale.mjs --npm build/console-browser-npm --out DIR [--width 1000]
//     [--max-bytes 153600] IN.png[:NAME.png] ...
import { createRequire } from 'node:module';
import fs from 'node:fs';
import path from 'node:path';
import zlib from 'node:zlib';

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

// In the page: the data URL drawn `w` wide; {width, height, rgba (base64)}.
async function draw([dataUrl, w]) {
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
  const d = ctx.getImageData(0, 0, c.width, c.height).data;
  let s = '';
  for (let i = 0; i < d.length; i += 0x8000) s += String.fromCharCode(...d.subarray(i, i + 0x8000));
  return { width: c.width, height: c.height, rgba: btoa(s) };
}

// Median cut over a 5-bit-per-channel histogram: `colours` boxes, each
// split along its widest channel at the pixel median. Returns the palette
// ([r, g, b] ...) and each histogram bin's palette index.
function medianCut(rgba, colours) {
  const hist = new Uint32Array(32768);
  for (let i = 0; i < rgba.length; i += 4) hist[((rgba[i] >> 3) << 10) | ((rgba[i + 1] >> 3) << 5) | (rgba[i + 2] >> 3)]++;
  const bins = [];
  for (let b = 0; b < hist.length; ++b) if (hist[b]) bins.push(b);
  const channel = (b, c) => (b >> (10 - 5 * c)) & 31;
  let boxes = [bins];
  while (boxes.length < colours) {
    let best = -1;
    let bestRange = 0;
    boxes.forEach((box, k) => {
      if (box.length < 2) return;
      for (let c = 0; c < 3; ++c) {
        let lo = 31;
        let hi = 0;
        for (const b of box) { const v = channel(b, c); lo = Math.min(lo, v); hi = Math.max(hi, v); }
        if (hi - lo > bestRange) { bestRange = hi - lo; best = k; }
      }
    });
    if (best < 0) break;
    const box = boxes[best];
    let c = 0;
    let range = -1;
    for (let k = 0; k < 3; ++k) {
      const vs = box.map((b) => channel(b, k));
      const r = Math.max(...vs) - Math.min(...vs);
      if (r > range) { range = r; c = k; }
    }
    box.sort((a, b) => channel(a, c) - channel(b, c));
    const total = box.reduce((n, b) => n + hist[b], 0);
    let acc = 0;
    let cut = 1;
    for (; cut < box.length - 1; ++cut) {
      acc += hist[box[cut - 1]];
      if (acc >= total / 2) break;
    }
    boxes = [...boxes.slice(0, best), box.slice(0, cut), box.slice(cut), ...boxes.slice(best + 1)];
  }
  const index = new Uint8Array(32768);
  const palette = boxes.map((box, k) => {
    const sum = [0, 0, 0];
    let n = 0;
    for (const b of box) {
      index[b] = k;
      for (let c = 0; c < 3; ++c) sum[c] += hist[b] * ((channel(b, c) << 3) + 4);
      n += hist[b];
    }
    return sum.map((v) => Math.round(v / n));
  });
  return { palette, index };
}

function chunk(type, data) {
  const head = Buffer.alloc(8);
  head.writeUInt32BE(data.length, 0);
  head.write(type, 4, 'latin1');
  const crc = Buffer.alloc(4);
  crc.writeUInt32BE(zlib.crc32(Buffer.concat([head.subarray(4), data])) >>> 0, 0);
  return Buffer.concat([head, data, crc]);
}

// An 8-bit indexed PNG of the pixels through the palette.
function indexedPng(w, h, rgba, { palette, index }) {
  const rows = Buffer.alloc((w + 1) * h);
  for (let y = 0; y < h; ++y) {
    rows[y * (w + 1)] = 0;  // filter: none (the usual best for palette images)
    for (let x = 0; x < w; ++x) {
      const i = 4 * (y * w + x);
      rows[y * (w + 1) + 1 + x] = index[((rgba[i] >> 3) << 10) | ((rgba[i + 1] >> 3) << 5) | (rgba[i + 2] >> 3)];
    }
  }
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(w, 0);
  ihdr.writeUInt32BE(h, 4);
  ihdr.set([8, 3, 0, 0, 0], 8);  // depth 8, colour type 3 (palette)
  return Buffer.concat([Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]), chunk('IHDR', ihdr),
    chunk('PLTE', Buffer.from(palette.flat())), chunk('IDAT', zlib.deflateSync(rows, { level: 9 })),
    chunk('IEND', Buffer.alloc(0))]);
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
    const img = await page.evaluate(draw, [url, width]);
    const rgba = Buffer.from(img.rgba, 'base64');
    let png = null;
    let colours = 256;
    for (; colours >= 16; colours /= 2) {
      png = indexedPng(img.width, img.height, rgba, medianCut(rgba, colours));
      if (png.length <= maxBytes) break;
    }
    fs.writeFileSync(out, png);
    const over = png.length > maxBytes;
    console.log(`${out}: ${img.width}x${img.height}, ${(png.length / 1024).toFixed(0)} KiB, ` +
      `${Math.max(colours, 16)} colours${over ? `, over ${maxBytes} bytes even so` : ''}`);
    if (over) failed++;
  }
} finally {
  await browser.close();
}
process.exit(failed ? 1 : 0);

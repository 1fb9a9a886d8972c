// The browser test's daemon: a cvbar-trackd on the synthetic rig with the
// console on an any-free port, run from a copy of the embedded default
// config (so that a teach is saved to a file the test reads) and a token
// file with a `control` and a `read` token (mode 0600, as the daemon wants).
import { spawn, execFileSync } from 'node:child_process';
import crypto from 'node:crypto';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

export function makeRunDir(trackd) {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'cvbar-console-browser-'));
  const config = path.join(dir, 'trackd.yaml');
  fs.writeFileSync(config, execFileSync(trackd, ['--print-config']));
  const control = crypto.randomBytes(18).toString('hex');
  const read = crypto.randomBytes(18).toString('hex');
  const tokens = path.join(dir, 'tokens');
  fs.writeFileSync(tokens, `control ${control} browser-test\nread ${read} browser-test-reader\n`, { mode: 0o600 });
  fs.chmodSync(tokens, 0o600);
  return { dir, config, tokens, control, read };
}

// The config file's line of marker `name` ("- {name: head.red, ...}").
export function markerLine(config, name) {
  const line = fs.readFileSync(config, 'utf8').split('\n').find((l) => l.includes(`name: ${name},`) ||
    l.includes(`name: ${name}}`));
  return line === undefined ? null : line.trim();
}

export class Daemon {
  constructor(trackd, run, root) {
    this.trackd = trackd;
    this.run = run;
    this.root = root;
    this.log = '';
    this.url = null;
    this.exited = false;
  }

  // Starts it and waits for "cvbar-trackd: console on http://ADDR:PORT/".
  start(timeoutMs) {
    const argv = ['--config', this.run.config, '--token-file', this.run.tokens, '--port', '0',
      '--set', 'console.enabled=true', '--set', 'console.port=0', '--stats-interval', '0'];
    if (this.root) argv.push('--set', `console.root=${path.resolve(this.root)}`);
    this.child = spawn(this.trackd, argv, { stdio: ['ignore', 'pipe', 'pipe'] });
    this.child.stdout.on('data', (d) => { this.log += d; });
    return new Promise((resolve, reject) => {
      const timer = setTimeout(() => reject(new Error(`no console URL within ${timeoutMs} ms: ${this.tail()}`)),
        timeoutMs);
      this.child.stderr.on('data', (d) => {
        this.log += d;
        const m = /console on (http:\/\/[^\s/]+\/)/.exec(this.log);
        if (m && !this.url) {
          this.url = m[1];
          clearTimeout(timer);
          resolve(this.url);
        }
      });
      this.child.on('exit', (code, signal) => {
        this.exited = true;
        clearTimeout(timer);
        if (!this.url) reject(new Error(`cvbar-trackd exited (${code ?? signal}): ${this.tail()}`));
      });
    });
  }

  alive() {
    return !this.exited;
  }

  tail() {
    return this.log.split('\n').slice(-15).join('\n');
  }

  async get(route) {
    const r = await fetch(new URL(route, this.url), { headers: { Authorization: `Bearer ${this.run.control}` } });
    if (!r.ok) throw new Error(`GET ${route}: ${r.status} ${await r.text()}`);
    return r.json();
  }

  async stop() {
    if (!this.child || this.exited) return;
    const done = new Promise((resolve) => this.child.on('exit', resolve));
    this.child.kill('SIGTERM');
    const timer = setTimeout(() => this.child.kill('SIGKILL'), 20000);
    await done;
    clearTimeout(timer);
  }
}

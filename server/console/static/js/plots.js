// The reconstruction page's plots (uPlot, loaded as vendor/uPlot.iife.min.js,
// a global): the last WINDOW_S seconds of the head's position (x, y, z),
// its speed and the pipeline's per-stage latency, from the state messages.
// Time is the capture clock of the state (t_capture_ns), shown in seconds
// before the newest sample.

const WINDOW_S = 10;
const REDRAW_MS = 200;
const STAGES = ['motion_ms', 'colour_ms', 'blob_ms', 'correspondence_ms', 'triangulation_ms',
  'objects_ms', 'total_ms'];
const PALETTE = ['#e53935', '#43a047', '#1e88e5', '#fb8c00', '#8e24aa', '#00acc1', '#212121'];

function plot(target, title, labels, unit) {
  if (typeof window.uPlot !== 'function') return null;
  const series = [{ label: 's' }, ...labels.map((l, i) => ({ label: l, stroke: PALETTE[i % PALETTE.length],
    width: 1.5, value: (u, v) => (v === null || v === undefined ? '—' : `${v.toFixed(3)} ${unit}`) }))];
  const opts = { title, width: 420, height: 220, scales: { x: { time: false } }, series,
    axes: [{ label: 's' }, { label: unit }] };
  return new window.uPlot(opts, [[], ...labels.map(() => [])], target);
}

export class Plots {
  constructor(head) {
    this.head = head;  // the head object's name, or null
    this.t = [];
    this.position = [[], [], []];
    this.speed = [];
    this.stages = STAGES.map(() => []);
    this.last = 0;
    this.position_plot = plot(document.getElementById('plot-position'), 'head position', ['x', 'y', 'z'], 'm');
    this.speed_plot = plot(document.getElementById('plot-speed'), 'head speed', ['speed'], 'm/s');
    this.latency_plot = plot(document.getElementById('plot-latency'), 'latency per stage',
      STAGES.map((s) => s.replace('_ms', '')), 'ms');
  }

  add(state) {
    const t = Number(state.t_capture_ns) / 1e9;
    if (!isFinite(t)) return;
    if (this.t.length && t <= this.t[this.t.length - 1]) {
      if (t < this.t[this.t.length - 1] - 1) this.clear();  // the clock went back: a new run
      else return;
    }
    const head = (state.objects || []).find((o) => o.name === this.head);
    const p = head && head.tracked !== false && Array.isArray(head.position) ? head.position : null;
    const v = head && Array.isArray(head.velocity) ? head.velocity : null;
    const pipeline = (state.stats && state.stats.pipeline) || {};
    this.t.push(t);
    for (let i = 0; i < 3; ++i) this.position[i].push(p ? p[i] : null);
    this.speed.push(v ? Math.hypot(v[0], v[1], v[2]) : null);
    STAGES.forEach((s, i) => this.stages[i].push(typeof pipeline[s] === 'number' ? pipeline[s] : null));
    while (this.t.length && this.t[0] < t - WINDOW_S) {
      this.t.shift();
      for (const a of [...this.position, this.speed, ...this.stages]) a.shift();
    }
    const now = performance.now();
    if (now - this.last >= REDRAW_MS) {
      this.last = now;
      this.redraw();
    }
  }

  clear() {
    for (const a of [this.t, ...this.position, this.speed, ...this.stages]) a.length = 0;
  }

  redraw() {
    const newest = this.t.length ? this.t[this.t.length - 1] : 0;
    const x = this.t.map((t) => t - newest);
    if (this.position_plot) this.position_plot.setData([x, ...this.position]);
    if (this.speed_plot) this.speed_plot.setData([x, this.speed]);
    if (this.latency_plot) this.latency_plot.setData([x, ...this.stages]);
  }
}

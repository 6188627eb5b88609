// The four charts (output vs reference, voltage with its limits, error, disturbance estimate vs truth) with uPlot:
// lanes in fixed colours, one time axis for all (zoom one, all follow; the cursor moves on all), a rolling window
// while a run goes and the whole run when it is over, and the changes applied during a run marked at their time.
// A lane switched off is left out; a diverged lane is marked where it diverged and leaves the y ranges to the
// lanes that carry on.

import { laneColor, laneMarker, laneTitle } from './catalog.js';
import { el } from './dom.js';
import { eventLabel } from './frames.js';
import { theme, tickFmt, valueFmt } from './plot.js';

const REF_COLOR = '#444b57';
const EVENT_COLOR = '#8e44ad';
const LIMIT_COLOR = '#d62728';
/** Markers on a lane's solid line, one every this many CSS pixels (each lane shifted, so they do not cover each other). */
const MARKER_EVERY_PX = 72;

/** Which series each chart draws for a lane of a given controller. */
export const CHARTS = [
  { id: 'output', title: 'Output y and reference q_ref', unit: 'rad', reference: true,
    series: () => [{ sig: 'y', label: 'y' }, { sig: 'q', label: 'q (true link)', dash: [2, 4], width: 1.25, optional: 'showTrue' }] },
  { id: 'voltage', title: 'Control voltage u (saturated)', unit: 'V', limits: true,
    series: () => [{ sig: 'u', label: 'u' }] },
  { id: 'error', title: 'Tracking error e = q_ref − y', unit: 'rad',
    series: () => [{ sig: 'e', label: 'e' }] },
  { id: 'disturbance', title: 'Disturbance: estimate d̂ (solid) vs true lumped d (dashed)', unit: 'rad/s²', robust: true,
    series: (controller) => [
      controller === 'pd' ? null : { sig: 'd_hat', label: 'd̂' },
      { sig: 'd_true', label: 'd (true)', dash: [6, 4], width: 1.25 },
    ].filter(Boolean) },
];

function fade(hex, alpha) {
  const n = parseInt(hex.slice(1), 16);
  return `rgba(${(n >> 16) & 255}, ${(n >> 8) & 255}, ${n & 255}, ${alpha})`;
}

export class Charts {
  /** `root`: the container; `uPlot`: the library (imported by the caller, so a missing one is its message). */
  constructor(root, uPlot, { onCursor = () => {}, onZoom = () => {}, onExact = () => {}, onView = () => {} } = {}) {
    this.root = root;
    this.uPlot = uPlot;
    this.onCursor = onCursor;
    this.onZoom = onZoom;
    // a reduced stream (px and window): the exact samples of a span zoomed into or paused on are asked for, and a
    // window or width the stream's columns no longer fit asks for the stream anew
    this.onExact = onExact;
    this.onView = onView;
    this.asked = null;
    this.viewAsked = null;
    this.plots = [];
    this.runs = [];
    this.window = 10;
    this.follow = true;
    this.userZoom = false;
    this.hidden = new Set();
    this.options = { uMax: 12, showTrue: false, controllers: {} };
    this.resizer = new ResizeObserver(() => this.resize());
    this.resizer.observe(root);
  }

  /** Take the charts away: the plots destroyed (uPlot's window listeners with them), the size no longer watched. */
  destroy() {
    this.resizer.disconnect();
    for (const p of this.plots) p.plot.destroy();
    this.plots = [];
    this.root.replaceChildren();
  }

  /**
   * Draw these runs (the first solid, a second one dashed for comparison). `options.controllers`: lane -> controller;
   * `options.uMax`: the voltage limit drawn; `options.showTrue`: draw the true angle q beside y.
   */
  setRuns(runs, options = {}) {
    this.runs = runs.filter(Boolean);
    this.options = { ...this.options, ...options };
    this.userZoom = false;
    this.build();
    this.update();
  }

  build() {
    this.root.style.gridTemplateColumns = `repeat(${this.columns()}, minmax(0, 1fr))`;
    for (const p of this.plots) p.plot.destroy();
    this.plots = [];
    this.root.replaceChildren();
    const width = this.width();
    // Axis text follows the page's font size, so large-font mode reaches the canvas too.
    const { rem, font, labelFont, grid, ticks } = theme();
    for (const spec of CHARTS) {
      const box = el('figure', { className: `chart chart-${spec.id}` },
        [el('figcaption', {}, [`${spec.title} `, el('span', { className: 'unit', text: `[${spec.unit}]` })])]);
      this.root.append(box);
      const { series, columns } = this.seriesFor(spec);
      this.pendingColumns = columns;
      const plot = new this.uPlot({
        width, height: this.height(), series, pxAlign: 0,
        scales: { x: { time: false }, y: { range: (u, min, max) => this.yRange(u, min, max, spec) } },
        axes: [
          { label: 't [s]', labelSize: Math.round(rem * 1.2), size: Math.round(rem * 2.4), font, labelFont, grid, ticks },
          { size: Math.round(rem * 3.8), font, grid: { ...grid }, ticks: { ...ticks }, values: (u, values) => values.map(tickFmt) },
        ],
        cursor: { sync: { key: 'pm1r', setSeries: false }, drag: { x: true, y: false, setScale: false } },
        // a lane's legend marker is its chart marker, filled in its colour (the shape by the stylesheet)
        legend: { live: true, markers: { fill: (u, i) => (u.series[i].marker ? u.series[i].stroke(u, i) : u.series[i].fill(u, i)) } },
        hooks: {
          draw: [(u) => this.drawMarks(u, spec), (u) => this.drawMarkers(u)],
          setSelect: [(u) => this.selected(u)],
          setCursor: [(u) => { if (u.cursor.idx !== null && u.cursor.idx !== undefined) this.onCursor(u.cursor.idx, u.data[0][u.cursor.idx]); }],
        },
      }, this.table(columns), box);
      touchCursor(plot.over, this.root);
      box.addEventListener('dblclick', () => {
        this.userZoom = false;
        this.update();
      });
      this.plots.push({ spec, plot, columns });
    }
  }

  /** uPlot series and, for each, where its values come from: [runIndex, lane, signal]. */
  seriesFor(spec) {
    const series = [{ label: 't [s]', value: (u, v) => (v === null || v === undefined ? '–' : v.toFixed(3)) }];
    const columns = [];
    this.runs.forEach((run, r) => {
      const tag = this.runs.length > 1 ? `${'AB'[r] ?? r + 1} ` : '';
      if (spec.reference && run.lanes.length) {
        series.push({ label: `${tag}q_ref`, stroke: REF_COLOR, width: r === 0 ? 2 : 1.25, dash: r === 0 ? [8, 5] : [2, 3],
          value: valueFmt });
        columns.push([r, run.lanes[0], 'q_ref']);
      }
      const lanes = run.lanes.filter((lane) => !this.hidden.has(lane));
      lanes.forEach((lane, li) => {
        // Lanes that track alike would hide each other: earlier lanes are drawn wider, underneath the later ones.
        const laneWidth = r === 0 ? 1.6 + 1.1 * (lanes.length - 1 - li) : 1.5;
        const controller = this.options.controllers?.[lane] ?? lane;
        const color = laneColor(lane, controller);
        const marker = laneMarker(lane, controller);
        for (const s of spec.series(controller)) {
          const show = s.optional ? Boolean(this.options[s.optional]) : true;
          series.push({
            // the dashed lines (q, d, a second run) say what they are by their dash; the solid ones carry a marker
            class: s.dash ? null : `marker-${marker}`,
            marker: s.dash ? null : marker,
            label: `${tag}${laneTitle(lane)} ${s.label}`,
            stroke: r === 0 ? color : fade(color, 0.75),
            width: s.width ?? laneWidth,
            dash: r === 0 ? s.dash : s.dash ?? [5, 4],
            show,
            value: valueFmt,
            spanGaps: false,
          });
          columns.push([r, lane, s.sig]);
        }
      });
    });
    return { series, columns };
  }

  /**
   * What the stream should send for these charts: a plot's width in pixel columns and the seconds it shows (the
   * rolling window), for the server to send each pixel column's min and max instead of every sample.
   */
  viewParams() {
    const plot = this.plots[0]?.plot;
    const px = plot ? plot.bbox.width / (devicePixelRatio || 1) : this.width() - 70;
    return { px: Math.max(100, Math.min(4096, Math.round(px))), window: Math.max(0.5, this.window) };
  }

  /** The width or window changed: when the stream's columns are now too coarse (or far too fine), ask anew. */
  checkView() {
    const asked = this.viewAsked;
    if (!asked) return;
    const now = this.viewParams();
    const ratio = (now.window / now.px) / (asked.window / asked.px);
    if (ratio < 0.8 || ratio > 2) {
      this.viewAsked = now;
      this.onView(now);
    }
  }

  /** The exact samples of the span drawn, when they are fetched and the charts are zoomed in or the run paused. */
  source(run) {
    const ex = run.exact;
    if (!ex || !run.view || !(this.userZoom || run.status === 'paused')) return run;
    return ex;
  }

  /** Zoomed in, or paused, on a reduced stream: ask for the exact samples of the span shown (once per span). */
  wantExact(run, x) {
    if (!run?.view || !x || !(this.userZoom || run.status === 'paused')) return;
    const [t0, t1] = x;
    const ex = run.exact;
    if (ex && ex.t0 <= t0 + run.ts && ex.t1 >= Math.min(t1, run.tReached) - run.ts) return;
    const key = `${run.id} ${t0} ${t1}`;
    if (this.asked === key) return;
    this.asked = key;
    this.onExact(run, Math.max(0, t0), t1);
  }

  /** The aligned data table: [t, ...series]; two runs are joined on their sample times. */
  table(columns) {
    if (this.runs.length <= 1) {
      const run = this.runs[0];
      if (!run) return [[]];
      const src = this.source(run);
      return [src.t, ...columns.map(([, lane, sig]) => src.data[lane]?.[sig] ?? [])];
    }
    const parts = this.runs.map((run, r) => [run.t, ...columns.filter(([ri]) => ri === r)
      .map(([, lane, sig]) => run.data[lane]?.[sig] ?? [])]);
    return this.uPlot.join(parts);
  }

  /** Draw everything anew (the page's font size changed). */
  rebuild() {
    this.build();
    this.update();
  }

  /** Leave out the lanes in `hidden` (switched off on the page), keeping the time span shown. */
  setHidden(hidden) {
    const same = hidden.size === this.hidden.size && [...hidden].every((lane) => this.hidden.has(lane));
    if (same) return;
    this.hidden = new Set(hidden);
    if (!this.plots.length) return;
    const x = this.userZoom ? [this.plots[0].plot.scales.x.min, this.plots[0].plot.scales.x.max] : null;
    this.build();
    this.update();
    if (x) this.setX(x[0], x[1]);
  }

  /** New samples arrived (or the window moved): redraw every chart on the current x range. */
  update() {
    if (!this.plots.length) return;
    const run = this.runs[0];
    const range = this.xRange();
    let shown = null;
    for (const { plot, columns } of this.plots) {
      plot.setData(this.table(columns), !this.userZoom && !range);
      // Setting x re-fits every y scale to the samples inside the window.
      const x = range ?? (this.userZoom ? [plot.scales.x.min, plot.scales.x.max] : null);
      if (x) plot.setScale('x', { min: x[0], max: x[1] });
      shown = x;
    }
    this.wantExact(run, shown);
    this.root.dataset.events = String(run ? run.events.length : 0);
    this.root.dataset.samples = String(run ? run.length : 0);
  }

  xRange() {
    const run = this.runs[0];
    if (!run) return null;
    if (this.userZoom) return null;
    const tEnd = Math.max(...this.runs.map((r) => (r.t.length ? r.t[r.t.length - 1] : 0)), 0);
    if (!run.finished && this.follow) {
      const w = Math.max(0.5, this.window);
      return [Math.max(0, tEnd - w), Math.max(w, tEnd)];
    }
    return [0, Math.max(tEnd, run.finished ? 0 : run.duration, 1e-3)];
  }

  setX(min, max) {
    for (const { plot } of this.plots) plot.setScale('x', { min, max });
  }

  /** A drag on any chart zooms every chart to that time span, and the view stops following the run. */
  selected(u) {
    const { left, width } = u.select;
    if (width < 3) return;
    const min = u.posToVal(left, 'x');
    const max = u.posToVal(left + width, 'x');
    u.setSelect({ left: 0, top: 0, width: 0, height: 0 }, false);
    this.userZoom = true;
    this.update(); // (the table of the exact samples, once they are in)
    this.setX(min, max);
    this.wantExact(this.runs[0], [min, max]);
    this.onZoom(min, max);
  }

  /**
   * The y range of a chart: of the lanes that have not diverged when some have (a lane's last samples before it
   * went non-finite are huge), with the voltage limits in view, robust to derivative spikes where asked.
   */
  yRange(u, min, max, spec) {
    const skip = this.divergedSeries(u);
    if (skip.size) [min, max] = visibleBounds(u, skip);
    if (spec.limits) return this.voltageRange(min, max);
    if (spec.robust) return robustRange(u, min, max, skip);
    if (min === null || max === null) return [null, null];
    return this.uPlot.rangeNum(min, max, 0.1, true);
  }

  /** Indices of the series of diverged lanes, when at least one drawn lane has not diverged (else none). */
  divergedSeries(u) {
    const entry = this.plots.find((p) => p.plot === u);
    const columns = entry ? entry.columns : this.pendingColumns ?? [];
    const bad = new Set();
    let good = 0;
    columns.forEach(([r, lane], i) => {
      if (this.runs[r]?.laneStatus?.[lane]?.status === 'diverged') bad.add(i + 1);
      else good++;
    });
    return good ? bad : new Set();
  }

  voltageRange(min, max) {
    const lim = this.options.uMax;
    if (!lim) return [min ?? -1, max ?? 1];
    return [Math.min(min ?? 0, -lim) - 0.12 * lim, Math.max(max ?? 0, lim) + 0.12 * lim];
  }

  /** The limits ±u_max on the voltage chart and a dashed line with a label at every change applied to the run. */
  drawMarks(u, spec) {
    const { ctx } = u;
    const { left, top, width, height } = u.bbox;
    const px = devicePixelRatio || 1;
    ctx.save();
    ctx.textAlign = 'left'; // uPlot leaves its axes' alignment on the context
    ctx.textBaseline = 'alphabetic';
    ctx.font = `${Math.round(theme().rem * 0.75) * px}px system-ui, sans-serif`;
    if (spec.limits && this.options.uMax) {
      ctx.strokeStyle = LIMIT_COLOR;
      ctx.fillStyle = LIMIT_COLOR;
      ctx.lineWidth = 1.25 * px;
      ctx.setLineDash([6 * px, 4 * px]);
      for (const v of [this.options.uMax, -this.options.uMax]) {
        const y = u.valToPos(v, 'y', true);
        ctx.beginPath();
        ctx.moveTo(left, y);
        ctx.lineTo(left + width, y);
        ctx.stroke();
        ctx.textAlign = 'right';
        ctx.fillText(`${v > 0 ? '+' : '−'}u_max = ${Math.abs(v)} V`, left + width - 6 * px, v > 0 ? y - 4 * px : y + 13 * px);
        ctx.textAlign = 'left';
      }
    }
    const run = this.runs[0];
    if (run) {
      ctx.strokeStyle = EVENT_COLOR;
      ctx.fillStyle = EVENT_COLOR;
      ctx.lineWidth = 1.5 * px;
      ctx.setLineDash([3 * px, 3 * px]);
      const { min, max } = u.scales.x;
      run.events.forEach((ev, i) => {
        if (ev.t < min || ev.t > max) return;
        const x = u.valToPos(ev.t, 'x', true);
        ctx.beginPath();
        ctx.moveTo(x, top);
        ctx.lineTo(x, top + height);
        ctx.stroke();
        const label = spec.id === 'output' ? `${i + 1}: ${eventLabel(ev.overrides)}` : `${i + 1}`;
        const w = ctx.measureText(label).width;
        const tx = x + 4 * px + w > left + width ? x - 4 * px - w : x + 4 * px;
        ctx.fillText(label, tx, top + 12 * px);
      });
      // Where a lane diverged: a line in its colour, named on the output chart.
      ctx.setLineDash([8 * px, 3 * px]);
      ctx.lineWidth = 2 * px;
      for (const lane of run.lanes) {
        const st = run.laneStatus?.[lane];
        if (this.hidden.has(lane) || st?.status !== 'diverged' || st.diverged_at === null || st.diverged_at === undefined) continue;
        if (st.diverged_at < min || st.diverged_at > max) continue;
        const color = laneColor(lane, this.options.controllers?.[lane]);
        const x = u.valToPos(st.diverged_at, 'x', true);
        ctx.strokeStyle = color;
        ctx.fillStyle = color;
        ctx.beginPath();
        ctx.moveTo(x, top);
        ctx.lineTo(x, top + height);
        ctx.stroke();
        if (spec.id === 'output') {
          const label = `${laneTitle(lane)} diverged`;
          const w = ctx.measureText(label).width;
          const tx = x + 4 * px + w > left + width ? x - 4 * px - w : x + 4 * px;
          ctx.fillText(label, tx, top + height - 6 * px);
        }
      }
    }
    ctx.restore();
  }

  /** A second cue besides the colour: each lane's solid line carries its marker (catalog.js) every so often. */
  drawMarkers(u) {
    const { ctx } = u;
    const px = devicePixelRatio || 1;
    const { left, width } = u.bbox;
    const t = u.data[0];
    if (!t.length) return;
    const r = 4 * px;
    ctx.save();
    ctx.setLineDash([]);
    ctx.lineWidth = 1.2 * px;
    ctx.strokeStyle = '#fff';
    let nth = 0;
    u.series.forEach((s, i) => {
      if (i === 0 || !s.marker || s.show === false) return;
      const shift = ((nth++ * 0.29) % 1) * MARKER_EVERY_PX * px;
      ctx.fillStyle = s._stroke ?? s.stroke;
      for (let x = left + shift + MARKER_EVERY_PX * px / 2; x < left + width; x += MARKER_EVERY_PX * px) {
        const idx = u.valToIdx(u.posToVal((x - left) / px, 'x'));
        const v = u.data[i][idx];
        if (v === null || v === undefined || !Number.isFinite(v)) continue;
        const cx = u.valToPos(t[idx], 'x', true);
        const cy = u.valToPos(v, 'y', true);
        if (cy < u.bbox.top || cy > u.bbox.top + u.bbox.height) continue;
        markerPath(ctx, s.marker, cx, cy, r);
        ctx.fill();
        ctx.stroke();
      }
    });
    ctx.restore();
  }

  width() {
    const w = this.root.clientWidth;
    const cols = this.columns();
    return Math.max(280, Math.floor((w - (cols - 1) * 16) / cols) - 2);
  }

  /** As the stylesheet lays them out: two columns once two charts of 380 px fit. */
  columns() {
    return this.root.clientWidth >= 2 * 380 + 16 ? 2 : 1;
  }

  height() {
    const big = document.documentElement.classList.contains('big');
    return Math.max(170, Math.min(big ? 340 : 260, Math.round(window.innerHeight * (big ? 0.27 : 0.22))));
  }

  resize() {
    this.root.style.gridTemplateColumns = `repeat(${this.columns()}, minmax(0, 1fr))`;
    const width = this.width();
    const height = this.height();
    for (const { plot } of this.plots) if (plot.width !== width || plot.height !== height) plot.setSize({ width, height });
    this.checkView();
  }

  /** The charts as one PNG (a Blob), titles included, on white. */
  async png() {
    const px = devicePixelRatio || 1;
    const canvases = this.plots.map((p) => p.plot.ctx.canvas);
    if (!canvases.length) return null;
    const cols = this.columns();
    const cw = Math.max(...canvases.map((c) => c.width));
    const ch = Math.max(...canvases.map((c) => c.height)) + 28 * px;
    const out = document.createElement('canvas');
    out.width = cw * cols;
    out.height = ch * Math.ceil(canvases.length / cols);
    const ctx = out.getContext('2d');
    ctx.fillStyle = '#fff';
    ctx.fillRect(0, 0, out.width, out.height);
    ctx.fillStyle = '#1b2330';
    ctx.font = `600 ${14 * px}px system-ui, sans-serif`;
    canvases.forEach((c, i) => {
      const x = (i % cols) * cw;
      const y = Math.floor(i / cols) * ch;
      const spec = this.plots[i].spec;
      ctx.fillText(`${spec.title} [${spec.unit}]`, x + 10 * px, y + 19 * px);
      ctx.drawImage(c, x, y + 28 * px);
    });
    return new Promise((resolve) => out.toBlob(resolve, 'image/png'));
  }
}

/** The path of a marker centred at (x, y) with "radius" r (canvas pixels). */
function markerPath(ctx, marker, x, y, r) {
  ctx.beginPath();
  if (marker === 'circle') ctx.arc(x, y, r, 0, 2 * Math.PI);
  else if (marker === 'triangle') {
    ctx.moveTo(x, y - 1.2 * r);
    ctx.lineTo(x + 1.1 * r, y + 0.75 * r);
    ctx.lineTo(x - 1.1 * r, y + 0.75 * r);
  } else if (marker === 'square') ctx.rect(x - 0.85 * r, y - 0.85 * r, 1.7 * r, 1.7 * r);
  else {
    ctx.moveTo(x, y - 1.2 * r);
    ctx.lineTo(x + 1.2 * r, y);
    ctx.lineTo(x, y + 1.2 * r);
    ctx.lineTo(x - 1.2 * r, y);
  }
  ctx.closePath();
}

/**
 * A finger on a chart moves the cursor of every chart, as the mouse does. uPlot listens to mouse events only and a
 * browser sends none while a finger moves, so each touch is passed on as a mousemove (uPlot's sync then moves the
 * other charts' cursors). A vertical swipe still scrolls the page (touch-action: pan-y in the stylesheet); once
 * touched, the legends keep showing the values under the cursor (there is no hover to show them by).
 */
function touchCursor(over, root) {
  const move = (e) => {
    const t = e.touches[0];
    if (!t) return;
    root.classList.add('touched');
    over.dispatchEvent(new MouseEvent('mousemove', { clientX: t.clientX, clientY: t.clientY, movementX: 1, bubbles: true }));
  };
  over.addEventListener('touchstart', move, { passive: true });
  over.addEventListener('touchmove', move, { passive: true });
}

// A derivative estimator's spike (MFC's differences at a jump of the sensor) would flatten everything else: when
// the extremes are far outside the bulk of the visible samples, the range covers the 1st..99th percentile.
function robustRange(u, min, max, skip = new Set()) {
  if (min === null || max === null) return [-1, 1];
  const [i0, i1] = visibleSpan(u);
  const stride = Math.max(1, Math.floor((i1 - i0) / 3000));
  const values = [];
  for (let s = 1; s < u.data.length; s++) {
    if ((u.series[s] && u.series[s].show === false) || skip.has(s)) continue;
    const d = u.data[s];
    for (let i = i0; i < i1; i += stride) if (d[i] !== null && d[i] !== undefined) values.push(d[i]);
  }
  const pad = (lo, hi) => { const p = (hi - lo) * 0.08 || Math.abs(hi) * 0.1 || 1; return [lo - p, hi + p]; };
  if (values.length < 20) return pad(min, max);
  values.sort((a, b) => a - b);
  const lo = values[Math.floor(values.length * 0.01)];
  const hi = values[Math.ceil(values.length * 0.99) - 1];
  return hi - lo < 0.1 * (max - min) ? pad(lo, hi) : pad(min, max);
}

/** The sample indices [i0, i1) inside the chart's x range. */
function visibleSpan(u) {
  const t = u.data[0];
  const { min: x0, max: x1 } = u.scales.x;
  let i0 = 0;
  let i1 = t.length;
  if (x0 !== null && x0 !== undefined) { while (i0 < t.length && t[i0] < x0) i0++; }
  if (x1 !== null && x1 !== undefined) { while (i1 > i0 && t[i1 - 1] > x1) i1--; }
  return [i0, i1];
}

/** Smallest and largest value in the x range of the shown series not in `skip`; nulls when there is none. */
function visibleBounds(u, skip) {
  const [i0, i1] = visibleSpan(u);
  let lo = Infinity;
  let hi = -Infinity;
  for (let s = 1; s < u.data.length; s++) {
    if ((u.series[s] && u.series[s].show === false) || skip.has(s)) continue;
    const d = u.data[s];
    for (let i = i0; i < i1; i++) {
      const v = d[i];
      if (v === null || v === undefined) continue;
      if (v < lo) lo = v;
      if (v > hi) hi = v;
    }
  }
  return lo <= hi ? [lo, hi] : [null, null];
}

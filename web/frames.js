// A run's signals as the browser holds them, built from stream frames (hello, chunk, end; the README's Server section) or from
// GET /api/runs/{id}/signals. Pure: no DOM, no uPlot, so `node --test web/tests/` covers the decoding.

import { RUN_FINISHED } from './catalog.js';
import { fmt } from './plot.js';

// The signals the dashboard draws: output and reference, voltage, errors, disturbance estimate and truth, the arm.
export const DRAWN = ['q_ref', 'y', 'q', 'u', 'e', 'e_true', 'd_hat', 'd_true', 'q_link'];

export class RunData {
  /** `lanes`: lane names in order; `signals`: signal names kept per lane (t is shared). */
  constructor({ id = null, lanes = [], signals = DRAWN, status = 'queued', duration = 0, ts = 0.001 } = {}) {
    this.id = id;
    this.signals = signals.filter((s) => s !== 't');
    this.status = status;
    this.duration = duration;
    this.ts = ts;
    this.tReached = 0;
    this.message = '';
    this.metrics = {};
    this.laneStatus = {};
    this.events = [];
    this.dropped = { frames: 0, samples: 0 };
    this.reset(lanes);
  }

  /** Forget every sample (a new history is coming); keep the run's identity. */
  reset(lanes = this.lanes) {
    this.lanes = [...lanes];
    this.t = [];
    this.data = Object.fromEntries(this.lanes.map((lane) => [lane, this.emptyLane()]));
    this.lastK = -1;
    this.jBase = null; // a reduced stream: the column at index 0 (two points a column)
    this.last = null; // a reduced stream: each lane's latest samples
    this.exact = null; // the exact samples of a span, fetched when the charts are zoomed in or the run paused
  }

  emptyLane() {
    return Object.fromEntries(this.signals.map((s) => [s, []]));
  }

  get finished() {
    return RUN_FINISHED.has(this.status);
  }

  get length() {
    return this.t.length;
  }

  /**
   * Apply one frame (an object, JSON text, or a binary chunk's ArrayBuffer); returns its type. A frame whose JSON
   * does not parse throws a SyntaxError.
   */
  apply(frame) {
    const f = typeof frame === 'string' ? JSON.parse(frame) : frame instanceof ArrayBuffer ? decodeChunk(frame) : frame;
    if (f.type === 'hello') this.hello(f);
    else if (f.type === 'chunk') this.chunk(f);
    else if (f.type === 'end') this.end(f);
    return f.type;
  }

  hello(f) {
    this.id = f.run ?? this.id;
    this.status = f.status ?? this.status;
    this.ts = f.ts ?? this.ts;
    this.duration = f.duration ?? this.duration;
    this.every = f.every ?? 1;
    // px and window asked: each column's extremes instead of every sample (null samples: every sample after all)
    this.view = f.view?.samples ? f.view : null;
    this.metricNames = f.metric_names ?? null;
    if (Array.isArray(f.signals)) this.signals = f.signals.filter((s) => s !== 't');
    this.reset(f.lanes ?? this.lanes);
    this.events = [];
    this.addEvents(f.events);
  }

  chunk(f) {
    if (f.view) {
      this.columns(f);
      return;
    }
    // A chunk may repeat samples we hold (a reconnect replays history from t = 0): keep only the new ones.
    const t = f.t ?? [];
    const every = this.every ?? 1;
    const kFirst = f.k0 === undefined ? null : Math.ceil(f.k0 / every) * every;  // k of t[0]
    let start = 0;
    if (kFirst !== null && this.lastK >= kFirst) start = Math.min(t.length, Math.floor((this.lastK - kFirst) / every) + 1);
    if (f.dropped && this.t.length) this.gap();
    for (let i = start; i < t.length; i++) this.t.push(t[i]);
    for (const lane of this.lanes) {
      const got = f.lanes?.[lane];
      const store = this.data[lane];
      for (const s of this.signals) {
        const values = got?.[s];
        for (let i = start; i < t.length; i++) store[s].push(values ? num(values[i]) : null);
      }
    }
    if (kFirst !== null && t.length > start) this.lastK = kFirst + (t.length - 1) * every;
    if (f.dropped) {
      this.dropped.frames += f.dropped.frames ?? 0;
      this.dropped.samples += f.dropped.samples ?? 0;
    }
    this.status = f.status ?? this.status;
    this.tReached = f.t_reached ?? (t.length ? t[t.length - 1] : this.tReached);
    if (f.metrics) this.metrics = f.metrics;
    if (f.lane_status) this.laneStatus = f.lane_status;
    this.addEvents(f.events);
  }

  /** A reduced chunk: its columns merged into those held (a column sent in parts, or again, is their union). */
  columns(f) {
    const { j0, n, samples } = f.view;
    if (n && this.jBase === null) this.jBase = j0;
    const ts = this.ts;
    if (n) {
      // columns not held yet: their two points' times, and nulls (a column nothing reached stays a gap)
      for (let j = this.jBase + this.t.length / 2; j < j0 + n; j++) {
        this.t.push(j * samples * ts, ((j + 1) * samples - 1) * ts);
        for (const lane of this.lanes) for (const s of this.signals) this.data[lane][s].push(null, null);
      }
      for (const lane of this.lanes) {
        const got = f.lanes?.[lane];
        for (const s of this.signals) {
          const values = got?.[s];
          if (values) mergeColumns(this.data[lane][s], 2 * (j0 - this.jBase), values);
        }
      }
    }
    if (f.view) this.last = f.last ?? null; // (a reduced chunk without them: the last column's are the latest)
    else if (f.last) this.last = f.last;
    if (f.dropped) {
      this.dropped.frames += f.dropped.frames ?? 0;
      this.dropped.samples += f.dropped.samples ?? 0;
    }
    this.status = f.status ?? this.status;
    this.tReached = f.t_reached ?? this.tReached;
    if (f.metrics) this.metrics = f.metrics;
    if (f.lane_status) this.laneStatus = f.lane_status;
    this.addEvents(f.events);
  }

  /** The exact samples of a span (GET .../signals?t0=&t1= as JSON), drawn instead of the columns where they cover. */
  setExact(table) {
    const part = RunData.fromSignals({ id: this.id, lanes: {}, scenario: { ts: this.ts } }, table);
    this.exact = part.t.length ? { t: part.t, data: part.data, t0: part.t[0], t1: part.t[part.t.length - 1] } : null;
  }

  end(f) {
    this.status = f.status ?? 'completed';
    this.tReached = f.t_reached ?? this.tReached;
    this.message = f.message ?? '';
    if (f.metrics) this.metrics = f.metrics;
    if (f.lane_status) this.laneStatus = f.lane_status;
    this.addEvents(f.events);
  }

  /** A row of nulls: uPlot breaks the lines there, so lost frames never draw as a straight segment. */
  gap() {
    const last = this.t[this.t.length - 1];
    this.t.push(last + this.ts * 1e-3);
    for (const lane of this.lanes) for (const s of this.signals) this.data[lane][s].push(null);
  }

  /** Events (changes applied to the run), each once, in time order (a rig run's summary at its end is the Rig
   * panel's: not a change). */
  addEvents(events) {
    for (const ev of events ?? []) {
      if (ev.rig) continue;
      if (!this.events.some((e) => e.sample === ev.sample && JSON.stringify(e.overrides) === JSON.stringify(ev.overrides))) {
        this.events.push(ev);
      }
    }
    this.events.sort((a, b) => a.t - b.t);
  }

  /** The latest finite value of a lane's signal, or null. */
  latest(lane, signal) {
    const last = this.last?.[lane]?.[signal];
    if (typeof last === 'number' && Number.isFinite(last)) return last;
    const values = this.data[lane]?.[signal];
    if (!values) return null;
    for (let i = values.length - 1; i >= 0 && i >= values.length - 50; i--) if (values[i] !== null) return values[i];
    return null;
  }

  /** The value of a lane's signal at index i (null outside). */
  at(lane, signal, i) {
    return this.data[lane]?.[signal]?.[i] ?? null;
  }

  /** A finished run from GET /api/runs/{id} and its GET .../signals?format=json answer. */
  static fromSignals(run, table) {
    const lanes = Object.keys(table.lanes ?? {});
    const out = new RunData({ id: run.id, lanes, status: run.status, duration: run.duration,
      ts: run.scenario?.ts ?? 0.001 });
    const first = lanes.length ? table.lanes[lanes[0]] : { t: [] };
    // Lanes share the sample times, but a diverged lane ends early: index everything by the longest lane.
    let longest = first;
    for (const lane of lanes) if ((table.lanes[lane].t ?? []).length > (longest.t ?? []).length) longest = table.lanes[lane];
    out.t = [...(longest.t ?? [])];
    for (const lane of lanes) {
      const src = table.lanes[lane];
      for (const s of out.signals) {
        const values = src[s] ?? [];
        out.data[lane][s] = out.t.map((_, i) => (i < values.length ? num(values[i]) : null));
      }
    }
    out.tReached = run.t ?? (out.t.length ? out.t[out.t.length - 1] : 0);
    out.message = run.message ?? '';
    out.metrics = Object.fromEntries(Object.entries(run.lanes ?? {}).map(([lane, l]) => [lane, l.metrics]));
    out.laneStatus = Object.fromEntries(Object.entries(run.lanes ?? {}).map(([lane, l]) =>
      [lane, { status: l.status, diverged_at: l.diverged_at }]));
    out.addEvents(run.events);
    return out;
  }
}

const LITTLE_ENDIAN = new Uint8Array(new Uint16Array([1]).buffer)[0] === 1;
const utf8 = new TextDecoder();

function floats(buffer, offset, n, dtype) {
  const wide = dtype === '<f8';
  if (!wide && dtype !== '<f4') throw new TypeError(`binary chunk: unknown dtype ${dtype}`);
  if (LITTLE_ENDIAN) return wide ? new Float64Array(buffer, offset, n) : new Float32Array(buffer, offset, n);
  const view = new DataView(buffer, offset, n * (wide ? 8 : 4));
  const out = wide ? new Float64Array(n) : new Float32Array(n);
  for (let i = 0; i < n; i++) out[i] = wide ? view.getFloat64(8 * i, true) : view.getFloat32(4 * i, true);
  return out;
}

/**
 * A binary chunk message (the stream's `format=binary`; layout in docs/rest-api.md) as the chunk frame it stands
 * for: its header's fields, `t` a Float64Array, `lanes[lane][signal]` Float32Arrays (nan where JSON has null). A
 * reduced chunk (px and window asked) takes its lanes and signals from the stream's `hello`: `view` {j0, n, samples},
 * `lanes[lane][signal]` each column's two extremes, and now and then `last[lane][signal]` and `metrics`.
 */
export function decodeChunk(buffer, hello = null) {
  const size = new DataView(buffer).getUint32(0, true);
  const f = JSON.parse(utf8.decode(new Uint8Array(buffer, 4, size)));
  if (f.layout.view) return decodeColumns(buffer, 4 + size, f, hello);
  const { n, lanes, signals } = f.layout;
  let offset = 4 + size;
  f.t = floats(buffer, offset, n, f.layout.t);
  offset += f.t.byteLength;
  f.lanes = {};
  for (const lane of lanes) {
    f.lanes[lane] = {};
    for (const s of signals) {
      f.lanes[lane][s] = floats(buffer, offset, n, f.layout.values);
      offset += f.lanes[lane][s].byteLength;
    }
  }
  delete f.layout;
  return f;
}

function decodeColumns(buffer, start, f, hello) {
  if (!hello) throw new TypeError('binary chunk: a reduced chunk needs the stream\'s hello');
  const [j0, n, samples] = f.layout.view;
  const signals = hello.signals.filter((s) => s !== 't');
  const rows = 2 * n + (f.layout.l ? 1 : 0);
  const values = floats(buffer, start, hello.lanes.length * signals.length * rows + (f.layout.m
    ? hello.lanes.length * hello.metric_names.length : 0), '<f4');
  let i = 0;
  f.view = { j0, n, samples };
  f.lanes = {};
  for (const lane of hello.lanes) {
    f.lanes[lane] = {};
    for (const s of signals) {
      f.lanes[lane][s] = values.subarray(i, i + 2 * n);
      i += 2 * n;
    }
  }
  if (f.layout.l) {
    f.last = {};
    for (const lane of hello.lanes) {
      f.last[lane] = {};
      for (const s of signals) f.last[lane][s] = num(values[i++]);
    }
  }
  if (f.layout.m) {
    f.metrics = {};
    for (const lane of hello.lanes) {
      f.metrics[lane] = {};
      for (const name of hello.metric_names) f.metrics[lane][name] = num(values[i++]);
    }
  }
  delete f.layout;
  return f;
}

/**
 * Merge columns (each two values: its extremes in the order they occurred) into `held` from index `at` (even):
 * the union of what is held and what came, the extremes kept in the order they occurred. What comes is later in
 * the run than what is held (the rest of a column) or the same again (a history sent anew): either way the merged
 * column's min and max are those of every sample that reached it.
 */
export function mergeColumns(held, at, values) {
  for (let i = 0; i + 1 < values.length; i += 2) {
    const [a, b] = mergePair(held[at + i], held[at + i + 1], num(values[i]), num(values[i + 1]));
    held[at + i] = a;
    held[at + i + 1] = b;
  }
}

/** Two columns' extremes (a1, b1 held; a2, b2 later) as one column's, in the order they occurred. */
export function mergePair(a1, b1, a2, b2) {
  const lo = (a, b) => (a === null ? b : b === null ? a : Math.min(a, b));
  const hi = (a, b) => (a === null ? b : b === null ? a : Math.max(a, b));
  const lo1 = lo(a1, b1);
  const lo2 = lo(a2, b2);
  if (lo1 === null) return [a2 ?? b2, b2 ?? a2];
  if (lo2 === null) return [a1 ?? b1, b1 ?? a1];
  const hi1 = hi(a1, b1);
  const hi2 = hi(a2, b2);
  const loNew = lo2 < lo1;
  const hiNew = hi2 > hi1;
  if (!loNew && !hiNew) return [a1 ?? b1, b1 ?? a1];
  if (loNew && hiNew) return [a2 ?? b2, b2 ?? a2];
  return loNew ? [hi1, lo2] : [lo1, hi2]; // the held extreme came first
}

/**
 * Reduce samples `values[k - k0]` (samples k0 ..) to columns of `samples` samples, as a reduced stream sends them:
 * the first column's index and each column's extremes in the order they occurred (null for no finite value).
 */
export function reduceColumns(values, k0, samples) {
  const j0 = Math.floor(k0 / samples);
  const j1 = Math.ceil((k0 + values.length) / samples);
  const out = [];
  for (let j = j0; j < j1; j++) {
    let lo = null;
    let hi = null;
    let loAt = 0;
    let hiAt = 0;
    for (let k = Math.max(j * samples, k0); k < Math.min((j + 1) * samples, k0 + values.length); k++) {
      const v = num(values[k - k0]);
      if (v === null) continue;
      if (lo === null || v < lo) { lo = v; loAt = k; }
      if (hi === null || v > hi) { hi = v; hiAt = k; }
    }
    out.push(loAt <= hiAt ? lo : hi, loAt <= hiAt ? hi : lo);
  }
  return { j0, values: out };
}

function num(v) {
  return typeof v === 'number' && Number.isFinite(v) ? v : null;
}

/** A short label of an event's overrides: "ADRC ω 200, disturbance off". */
export function eventLabel(overrides) {
  const names = { omega: 'ω', beta_hat: 'β̂', alpha_hat: 'α̂', n_ext: 'ESO+', kp: 'kp', kd: 'kd', ki: 'ki',
    b_hat: 'b̂', window: 'window', derivative: 'y″', discretization: 'ESO', noise_std: 'noise' };
  return Object.entries(overrides ?? {}).map(([path, value]) => {
    const parts = path.split('.');
    if (path === 'disturbance.enabled') return value ? 'disturbance on' : 'disturbance off';
    if (parts[0] === 'lanes' && parts.length === 3) return `${parts[1].toUpperCase()} ${names[parts[2]] ?? parts[2]} ${fmt(value)}`;
    const section = parts[0] === 'disturbance' ? 'd' : parts[0] === 'reference' ? 'ref' : '';
    // the terms a reference or disturbance adds: "ref term 2 amplitude 0.7", a term added or removed "d: 1 term"
    if (parts[1] === 'extra' && parts.length === 2 && Array.isArray(value)) {
      return `${section}: ${value.length + 1} term${value.length ? 's' : ''}`;
    }
    const term = parts[1] === 'extra' && /^\d+$/.test(parts[2] ?? '') ? `term ${Number(parts[2]) + 2} ` : '';
    const leaf = parts[parts.length - 1];
    return `${section ? `${section} ` : ''}${term}${names[leaf] ?? leaf} ${fmt(value)}`;
  }).join(', ');
}

// The teacher's console without the page: the class stream's messages (WS /api/classes/{id}/watch) merged into
// rolling sparkline buffers, one per live run; whether a student is connected, what they are doing, how long their
// progress has stood still; the roster sorted and filtered; and the feed that keeps the console's copy of the class
// fresh (the stream, or GET /api/classes/{id} every POLL_MS where there is none). The clock, the timers, the socket
// and the API come in, so the node tests drive all of it with made-up messages.

/** A student is connected when their last request is at most this old [ms]. */
export const CONNECTED_MS = 30_000;
/** The roster is read this often when the class stream is not there [ms]. */
export const POLL_MS = 2000;
/** A sparkline shows this much of a run's simulated time [s]. */
export const SPARK_WINDOW_S = 20;
/** The stream is tried again after this long, when it dropped after it had opened [ms]. */
export const RECONNECT_MS = 5000;

export const SORTS = ['name', 'status', 'progress'];
export const FILTERS = ['all', 'not-started', 'running', 'passed', 'stuck'];

/** Whether `student` was seen within `windowMs` of `now` (ms since the epoch). */
export function connected(student, now, windowMs = CONNECTED_MS) {
  const seen = Date.parse(student?.last_seen ?? '');
  return Number.isFinite(seen) && now - seen <= windowMs;
}

/** The live run a tile shows: the first running one, else the first paused or queued, else null. */
export function liveRun(student) {
  const runs = student?.live ?? [];
  return runs.find((r) => r.status === 'running') ?? runs.find((r) => r.status === 'paused') ?? runs[0] ?? null;
}

const STATUS_ORDER = { running: 0, paused: 1, queued: 2 };

/** What a student is doing, in one word: running, paused, queued (their live run), else passed, started or none. */
export function activity(student) {
  const run = liveRun(student);
  if (run) return run.status;
  if ((student?.passed ?? []).length) return 'passed';
  if (student?.lesson) return 'started';
  return 'none';
}

/** What a student's progress is, as one string: it changes when their lesson, step or passed lessons change. */
export function progressKey(student) {
  return JSON.stringify([student?.lesson ?? null, student?.step ?? null, [...(student?.passed ?? [])].sort()]);
}

/**
 * When each student's progress last changed, as far as this console has seen: `observe(students, now)` after
 * every roster read; `since(id)` the time [ms] of the last change (the first sight counts as one).
 */
export class ProgressClock {
  constructor() {
    this.seen = new Map(); // student id -> { key, since }
  }

  observe(students, now) {
    for (const s of students ?? []) {
      const key = progressKey(s);
      const held = this.seen.get(s.id);
      if (!held || held.key !== key) this.seen.set(s.id, { key, since: now });
    }
  }

  since(id) {
    return this.seen.get(id)?.since ?? null;
  }
}

/**
 * Whether `student` is stuck: no lesson passed and no change in their progress for `minutes` (by `clock`, at
 * `now`). A student the clock has not seen is not stuck.
 */
export function stuck(student, clock, now, minutes) {
  if (!(Number.isFinite(minutes) && minutes > 0)) throw new RangeError(`stuck for: ${minutes} minutes, must be a number > 0`);
  if ((student.passed ?? []).length) return false;
  const since = clock.since(student.id);
  return since !== null && now - since >= minutes * 60_000;
}

/** Whether `student` is in `filter` (one of FILTERS); `ctx`: { clock, now, minutes } for 'stuck'. */
export function matches(student, filter, ctx = {}) {
  switch (filter) {
    case 'all': return true;
    case 'not-started': return !liveRun(student) && !student.lesson && !(student.passed ?? []).length;
    case 'running': return liveRun(student)?.status === 'running';
    case 'passed': return (student.passed ?? []).length > 0;
    case 'stuck': return stuck(student, ctx.clock, ctx.now, ctx.minutes);
    default: throw new RangeError(`filter = ${JSON.stringify(filter)}: not one of ${FILTERS.join(', ')}`);
  }
}

const byName = (a, b) => a.name.localeCompare(b.name, undefined, { sensitivity: 'base' }) || a.id.localeCompare(b.id);
const order = (s) => STATUS_ORDER[liveRun(s)?.status] ?? 3;
const progressOf = (s) => [(s.passed ?? []).length, s.lesson ? 1 : 0, s.step ?? -1];

/** The roster as the console lists it: sorted by `sort` (one of SORTS), those in `filter` only. A new array. */
export function arrange(students, { sort = 'name', filter = 'all', ...ctx } = {}) {
  if (!SORTS.includes(sort)) throw new RangeError(`sort = ${JSON.stringify(sort)}: not one of ${SORTS.join(', ')}`);
  const kept = (students ?? []).filter((s) => matches(s, filter, ctx));
  if (sort === 'name') return kept.sort(byName);
  if (sort === 'status') return kept.sort((a, b) => order(a) - order(b) || byName(a, b));
  return kept.sort((a, b) => {
    const [pa, pb] = [progressOf(a), progressOf(b)];
    for (let i = 0; i < pa.length; i++) if (pa[i] !== pb[i]) return pb[i] - pa[i]; // the furthest first
    return byName(a, b);
  });
}

/**
 * Each live run's latest samples for its sparkline: per run and lane, `t`, `e` [rad] and `u` [V] over the last
 * `windowS` simulated seconds. `merge(runs)` takes a tick's `runs`; samples at or before those held are dropped
 * (a tick repeated after a reconnect adds nothing).
 */
export class Sparks {
  constructor({ windowS = SPARK_WINDOW_S } = {}) {
    if (!(Number.isFinite(windowS) && windowS > 0)) throw new RangeError(`Sparks: windowS = ${windowS}, must be > 0`);
    this.windowS = windowS;
    this.runs = new Map(); // run id -> { status, t, lanes: { lane: { t, e, u } } }
  }

  merge(runs) {
    for (const [id, r] of Object.entries(runs ?? {})) {
      const held = this.runs.get(id) ?? { status: r.status, t: 0, lanes: {} };
      held.status = r.status ?? held.status;
      if (Number.isFinite(r.t)) held.t = r.t;
      for (const [lane, s] of Object.entries(r.lanes ?? {})) {
        const buf = held.lanes[lane] ??= { t: [], e: [], u: [] };
        const t = s.t ?? [];
        if (!(Array.isArray(t) && Array.isArray(s.e) && Array.isArray(s.u) && s.e.length === t.length
          && s.u.length === t.length)) {
          throw new TypeError(`tick: run ${id} lane ${lane}: t, e and u must be arrays of one length`);
        }
        const last = buf.t.length ? buf.t[buf.t.length - 1] : -Infinity;
        for (let i = 0; i < t.length; i++) {
          if (!(t[i] > last)) continue;
          buf.t.push(t[i]);
          buf.e.push(s.e[i]);
          buf.u.push(s.u[i]);
        }
        const from = (buf.t.length ? buf.t[buf.t.length - 1] : 0) - this.windowS;
        let cut = 0;
        while (cut < buf.t.length && buf.t[cut] < from) cut += 1;
        if (cut) for (const k of ['t', 'e', 'u']) buf[k].splice(0, cut);
      }
      this.runs.set(id, held);
    }
  }

  /** Forget the runs not in `ids` (those no longer live). */
  retain(ids) {
    const keep = new Set(ids);
    for (const id of this.runs.keys()) if (!keep.has(id)) this.runs.delete(id);
  }

  get(id) {
    return this.runs.get(id) ?? null;
  }
}

/**
 * One message of the class stream (text): `{ type: 'class', class }` or `{ type: 'tick', at, runs }`, checked.
 * Returns the message; a message of another type is returned as it is (to be ignored); text that is not such a
 * message throws a TypeError (or SyntaxError) naming what is wrong.
 */
export function parseMessage(text) {
  const msg = typeof text === 'string' ? JSON.parse(text) : text;
  if (!msg || typeof msg !== 'object' || typeof msg.type !== 'string') {
    throw new TypeError('class stream: a message must be an object with a "type"');
  }
  if (msg.type === 'class' && !(msg.class && typeof msg.class === 'object' && Array.isArray(msg.class.students))) {
    throw new TypeError('class stream: a "class" message must carry the class with its students');
  }
  if (msg.type === 'tick' && !(msg.runs && typeof msg.runs === 'object')) {
    throw new TypeError('class stream: a "tick" message must carry "runs"');
  }
  return msg;
}

/**
 * The console's copy of a class, kept fresh: the class stream when the server has one (`onClass(class)` on each
 * "class" message, `onTick(runs)` on each tick), else GET /api/classes/{id} every POLL_MS (`onClass` only: no
 * sparklines). A stream that never opened (the server has none, or refused it) falls back to polling for good;
 * one that dropped after it had opened is polled meanwhile and tried again after RECONNECT_MS.
 * `socket(url)`: a WebSocket-like object; `url()`: the stream's URL (async: a fresh ticket each time, or null
 * for no stream); `getClass()`: the roster (async); `onMode(mode)`: 'stream' or 'polling'; `onError(err)`.
 */
export class ClassFeed {
  constructor({ url, socket, getClass, onClass, onTick = () => {}, onMode = () => {}, onError = () => {},
    timers = globalThis, pollMs = POLL_MS, reconnectMs = RECONNECT_MS }) {
    Object.assign(this, { url, socket, getClass, onClass, onTick, onMode, onError, timers, pollMs, reconnectMs });
    this.ws = null;
    this.pollTimer = null;
    this.retryTimer = null;
    this.closed = false;
    this.mode = null;
    this.streamed = false; // the stream opened once: it exists
  }

  setMode(mode) {
    if (this.mode === mode) return;
    this.mode = mode;
    this.onMode(mode);
  }

  async start() {
    this.closed = false;
    let href = null;
    try { href = await this.url(); } catch (err) { this.onError(err); }
    if (this.closed) return;
    if (!href) { this.poll(); return; }
    const ws = this.socket(href);
    this.ws = ws;
    let opened = false;
    ws.onopen = () => { opened = true; this.streamed = true; this.stopPolling(); this.setMode('stream'); };
    ws.onmessage = (ev) => {
      if (this.ws !== ws) return;
      let msg;
      try { msg = parseMessage(ev.data); } catch (err) { this.onError(err); return; }
      if (msg.type === 'class') this.onClass(msg.class);
      else if (msg.type === 'tick') this.onTick(msg.runs, msg.at);
    };
    ws.onclose = () => {
      if (this.ws !== ws) return;
      this.ws = null;
      if (this.closed) return;
      this.poll();
      if (opened || this.streamed) this.retryTimer = this.timers.setTimeout(() => { this.retryTimer = null; this.start(); }, this.reconnectMs);
    };
  }

  /** Read the roster now and every pollMs, until the stream opens or the feed is closed. */
  poll() {
    this.setMode('polling');
    if (this.pollTimer !== null) return;
    const once = async () => {
      try {
        const c = await this.getClass();
        if (!this.closed && this.mode === 'polling') this.onClass(c);
      } catch (err) {
        if (!this.closed) this.onError(err);
      }
      if (!this.closed && this.mode === 'polling') this.pollTimer = this.timers.setTimeout(once, this.pollMs);
      else this.pollTimer = null;
    };
    this.pollTimer = -1; // (taken: one loop at a time)
    once();
  }

  stopPolling() {
    if (this.pollTimer !== null && this.pollTimer !== -1) this.timers.clearTimeout(this.pollTimer);
    this.pollTimer = null;
  }

  /** Read the roster once now (after the console changed something), whatever the mode. */
  async refresh() {
    try {
      const c = await this.getClass();
      if (!this.closed) this.onClass(c);
    } catch (err) {
      if (!this.closed) this.onError(err);
    }
  }

  close() {
    this.closed = true;
    this.stopPolling();
    if (this.retryTimer !== null) this.timers.clearTimeout(this.retryTimer);
    this.retryTimer = null;
    const ws = this.ws;
    this.ws = null;
    if (ws) ws.close(1000);
  }
}

/** ws:// or wss:// URL of a class's stream, from the page's location, with a one-time ticket. */
export function watchUrl(base, classId, ticket = null) {
  const url = new URL(`api/classes/${classId}/watch`, base);
  url.protocol = url.protocol === 'https:' ? 'wss:' : 'ws:';
  if (ticket) url.searchParams.set('ticket', ticket);
  return url.href;
}

/** The SVG points of a sparkline of `values` at times `t`, scaled into `width` x `height` (y grows down). */
export function sparkPoints(t, values, { width, height, t0 = null, t1 = null, lo = null, hi = null }) {
  const n = Math.min(t?.length ?? 0, values?.length ?? 0);
  if (!n) return '';
  const start = t0 ?? t[0];
  const end = t1 ?? t[n - 1];
  let min = lo;
  let max = hi;
  if (min === null || max === null) {
    min = Infinity; max = -Infinity;
    for (let i = 0; i < n; i++) if (Number.isFinite(values[i])) { min = Math.min(min, values[i]); max = Math.max(max, values[i]); }
    if (!Number.isFinite(min)) return '';
  }
  const span = max - min || 1;
  const dt = end - start || 1;
  const pts = [];
  for (let i = 0; i < n; i++) {
    if (!Number.isFinite(values[i])) continue;
    const x = ((t[i] - start) / dt) * width;
    const y = height - ((values[i] - min) / span) * height;
    pts.push(`${x.toFixed(1)},${y.toFixed(1)}`);
  }
  return pts.join(' ');
}

/** The range of `values` over every lane of a spark run's `signal`: [lo, hi], symmetric about 0, or null. */
export function sparkRange(run, signal) {
  let m = 0;
  for (const s of Object.values(run?.lanes ?? {})) for (const v of s[signal] ?? []) if (Number.isFinite(v)) m = Math.max(m, Math.abs(v));
  return m > 0 ? [-m, m] : null;
}

/** A push in words, for the console's line and the student's note. */
export function describePush(push) {
  if (!push) return 'nothing pushed';
  if (push.lesson) return `the lesson ${push.lesson}`;
  const n = Object.keys(push.overrides ?? {}).length;
  return `the preset ${push.preset ?? 'demo'}${n ? ` with ${n} change${n === 1 ? '' : 's'}` : ''}`;
}

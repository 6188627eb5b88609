// The page's address: which view it shows (#/live, #/sweeps, #/analysis, #/lessons/ID, the teacher's console
// #/class/ID and the projector's #/spotlight/ID, the class id optional) and, on the live view, the
// share state (the preset, the overrides and the pace, scenario.js's share link: #preset=demo&lanes.adrc.omega=80).
// Every write of the address goes through one pacer per page (`pageAddress()`: the router, the lessons' ?lesson=ID,
// the sweep page's #sweep=ID): at most one history.replaceState per MIN_INTERVAL_MS and MAX_PER_WINDOW in any
// WINDOW_MS (Safari refuses more than 100 in 30 s), the last state always written once the pacing allows.
// `location`, `history` and the timers come in (node tests use fakes).

import { decodeShare, encodeShare } from './scenario.js';

export const MIN_INTERVAL_MS = 1000;
export const WINDOW_MS = 30000;
export const MAX_PER_WINDOW = 80;
const LESSON_ID = /^[a-z0-9][a-z0-9-]{0,63}$/;
const CLASS_ID = /^[0-9a-f]{8}$/;

/** The route of an address's hash: `{ view, id, share }`; a bare share state (or nothing) is the live view. */
export function parseRoute(hash) {
  const text = String(hash ?? '').replace(/^#/, '');
  const route = /^\/([a-z]+)(?:\/([^?]*))?(?:\?(.*))?$/.exec(text);
  if (!route) return { view: 'live', id: null, share: decodeShare(text) };
  const [, view, id, query] = route;
  if (view === 'lessons' && id && LESSON_ID.test(id)) return { view, id, share: decodeShare(query ?? '') };
  if (view === 'class' || view === 'spotlight') return { view, id: id && CLASS_ID.test(id) ? id : null, share: decodeShare('') };
  if (['live', 'sweeps', 'analysis', 'lessons'].includes(view)) return { view, id: null, share: decodeShare(query ?? '') };
  return { view: 'live', id: null, share: decodeShare('') };
}

/**
 * The address as the page wants it, written at a paced rate: `set({ hash, params })` changes the hash and/or query
 * parameters (a value of null removes one), gathered with what waits; the write happens at once when the pacing
 * allows, else once it does. `minIntervalMs`, `windowMs`, `maxPerWindow`: the pacing.
 */
export class Address {
  constructor({ location = globalThis.location, history = globalThis.history, timers = globalThis,
    now = () => Date.now(), minIntervalMs = MIN_INTERVAL_MS, windowMs = WINDOW_MS, maxPerWindow = MAX_PER_WINDOW } = {}) {
    for (const [name, value] of Object.entries({ minIntervalMs, windowMs, maxPerWindow })) {
      if (!(Number.isFinite(value) && value > 0)) throw new RangeError(`Address: ${name} = ${value}, must be a number > 0`);
    }
    Object.assign(this, { location, history, timers, now, minIntervalMs, windowMs, maxPerWindow });
    this.hashWanted = null; // the hash waiting to be written, or null
    this.params = {}; // query parameters waiting to be written: name -> value (null: removed)
    this.timer = null;
    this.lastWrite = -Infinity;
    this.times = []; // when the writes of the last window were
    this.writes = 0;
  }

  /** Want `hash` (with its '#') and/or the query `params`; written as soon as the pacing allows. */
  set({ hash = null, params = {} } = {}) {
    if (hash !== null) this.hashWanted = hash;
    Object.assign(this.params, params);
    this.flush();
  }

  /** The address (path, query and hash) as it is or is about to be. */
  get target() {
    const loc = this.location;
    const query = new URLSearchParams(loc.search ?? '');
    for (const [name, value] of Object.entries(this.params)) {
      if (value === null || value === undefined) query.delete(name);
      else query.set(name, String(value));
    }
    const search = query.toString();
    const hash = this.hashWanted ?? loc.hash ?? '';
    return `${loc.pathname ?? ''}${search ? `?${search}` : ''}${hash}`;
  }

  /** The hash as it is or is about to be. */
  get hash() {
    return this.hashWanted ?? this.location.hash;
  }

  /** The whole URL as it is or is about to be (what a share link copies). */
  get href() {
    return new URL(this.target, this.location.href).href;
  }

  get waiting() {
    return this.hashWanted !== null || Object.keys(this.params).length > 0;
  }

  /** The soonest time [ms, of `now()`] the next write may be. */
  nextAllowed() {
    const t = this.now();
    this.times = this.times.filter((at) => at > t - this.windowMs);
    let at = this.lastWrite + this.minIntervalMs;
    if (this.times.length >= this.maxPerWindow) at = Math.max(at, this.times[this.times.length - this.maxPerWindow] + this.windowMs);
    return at;
  }

  /** Write what waits now if the pacing allows, else once it does. */
  flush() {
    if (!this.waiting) return;
    const wait = this.nextAllowed() - this.now();
    if (wait > 0) {
      if (this.timer === null) this.timer = this.timers.setTimeout(() => { this.timer = null; this.flush(); }, wait);
      return;
    }
    const target = this.target;
    this.hashWanted = null;
    this.params = {};
    const loc = this.location;
    if (target === `${loc.pathname ?? ''}${loc.search ?? ''}${loc.hash ?? ''}`) return;
    this.lastWrite = this.now();
    this.times.push(this.lastWrite);
    this.writes += 1;
    try {
      this.history.replaceState(null, '', target);
    } catch { /* a browser that refuses (Safari's SecurityError): the link lags, the page goes on */ }
  }

  destroy() {
    this.timers.clearTimeout(this.timer);
    this.timer = null;
  }
}

let page = null;

/** The page's one Address: every write of the page's address goes through it. */
export function pageAddress() {
  page ??= new Address();
  return page;
}

/** The screen a route shows (screens.js): the dashboard's for the live view, Analysis and a lesson; null for the
 * sweeps, which are a page of their own (sweep.html). */
export function screenOf(route) {
  return route.view === 'sweeps' ? null : 'dashboard';
}

export class Router {
  /**
   * `onRoute(route)` when the user changes the address (not when this router writes it). With the page's own
   * location and history the writes go through `pageAddress()`; with others (the node tests' fakes), through an
   * Address of their own, paced by `pacing` ({ minIntervalMs, windowMs, maxPerWindow }); or through `address`.
   */
  constructor({ location = globalThis.location, history = globalThis.history, timers = globalThis,
    now = () => Date.now(), onRoute = () => {}, pacing = {}, address = null } = {}) {
    Object.assign(this, { location, onRoute });
    const own = location === globalThis.location && history === globalThis.history && !Object.keys(pacing).length;
    this.address = address ?? (own ? pageAddress() : new Address({ location, history, timers, now, ...pacing }));
    this.onHash = () => this.onRoute(parseRoute(this.location.hash));
  }

  start() {
    globalThis.addEventListener?.('hashchange', this.onHash);
  }

  destroy() {
    globalThis.removeEventListener?.('hashchange', this.onHash);
    this.address.destroy();
  }

  /** The share state of the live view: `{ preset, overrides, pace }` as scenario.js's encodeShare takes it. */
  static hashOf(share) {
    return `#${encodeShare(share)}`;
  }

  /** The address's hash as it is or is about to be. */
  get hash() {
    return this.address.hash;
  }

  /** The whole URL as it is or is about to be. */
  get href() {
    return this.address.href;
  }

  get writes() {
    return this.address.writes;
  }

  /** The address follows `share`, written as soon as the pacing allows (a drag, a key held: the last state lands). */
  share(share) {
    const hash = Router.hashOf(share);
    if (hash === this.hash) return;
    this.address.set({ hash });
  }

  /** Write what waits as soon as the pacing allows. */
  flush() {
    this.address.flush();
  }
}

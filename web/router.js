// The page's address: which view it shows (#/live, #/sweeps, #/analysis, #/lessons/ID) and, on the live view, the
// share state (the preset, the overrides and the pace, scenario.js's share link: #preset=demo&lanes.adrc.omega=80).
// The address follows the edits at most every MIN_INTERVAL_MS, at once on a slider's release: Safari refuses more
// than 100 history.replaceState calls in 30 s. `location`, `history` and the timers come in (node tests use fakes).

import { decodeShare, encodeShare } from './scenario.js';

export const MIN_INTERVAL_MS = 250;
const LESSON_ID = /^[a-z0-9][a-z0-9-]{0,63}$/;

/** The route of an address's hash: `{ view, id, share }`; a bare share state (or nothing) is the live view. */
export function parseRoute(hash) {
  const text = String(hash ?? '').replace(/^#/, '');
  const route = /^\/([a-z]+)(?:\/([^?]*))?(?:\?(.*))?$/.exec(text);
  if (!route) return { view: 'live', id: null, share: decodeShare(text) };
  const [, view, id, query] = route;
  if (view === 'lessons' && id && LESSON_ID.test(id)) return { view, id, share: decodeShare(query ?? '') };
  if (['live', 'sweeps', 'analysis', 'lessons'].includes(view)) return { view, id: null, share: decodeShare(query ?? '') };
  return { view: 'live', id: null, share: decodeShare('') };
}

export class Router {
  /** `onRoute(route)` when the user changes the address (not when this router writes it). */
  constructor({ location = globalThis.location, history = globalThis.history, timers = globalThis,
    now = () => Date.now(), onRoute = () => {} } = {}) {
    Object.assign(this, { location, history, timers, now, onRoute });
    this.pending = null; // the hash waiting to be written
    this.timer = null;
    this.lastWrite = -Infinity;
    this.writes = 0;
    this.onHash = () => this.onRoute(parseRoute(this.location.hash));
  }

  start() {
    globalThis.addEventListener?.('hashchange', this.onHash);
  }

  destroy() {
    globalThis.removeEventListener?.('hashchange', this.onHash);
    this.timers.clearTimeout(this.timer);
  }

  /** The share state of the live view: `{ preset, overrides, pace }` as scenario.js's encodeShare takes it. */
  static hashOf(share) {
    return `#${encodeShare(share)}`;
  }

  /** The address's hash as it is or is about to be. */
  get hash() {
    return this.pending ?? this.location.hash;
  }

  /** The address follows `share`; `now`: write it at once (a slider released, a click), else at the paced rate. */
  share(share, { now = true } = {}) {
    const hash = Router.hashOf(share);
    if (hash === this.hash && this.pending === null) return;
    this.pending = hash;
    const wait = this.lastWrite + MIN_INTERVAL_MS - this.now();
    if (now || wait <= 0) this.flush();
    else if (this.timer === null) this.timer = this.timers.setTimeout(() => this.flush(), wait);
  }

  /** Write the waiting hash now. */
  flush() {
    this.timers.clearTimeout(this.timer);
    this.timer = null;
    const hash = this.pending;
    this.pending = null;
    if (hash === null || hash === this.location.hash) return;
    this.lastWrite = this.now();
    this.writes += 1;
    try {
      this.history.replaceState(null, '', hash);
    } catch { /* a browser that refuses (Safari's SecurityError): the link lags, the page goes on */ }
  }
}

// A sweep's life on the page, without the page: started (POST /api/sweeps) or opened, followed until it is over
// (asked every POLL_MS), cancelled, and its grid fetched for the metric chosen; the list of the sweeps the server
// keeps. Everything it learns goes to the store under a name (events.js's SWEEP_EVENTS); the API, the address and
// the clock come in, so the node tests drive it with fakes.

import { SWEEP_FINISHED } from '../catalog.js';
import { SWEEP_EVENTS } from '../events.js';

export const POLL_MS = 300;

/** The sweep endpoints, through api.js's `request(method, path, options)`. */
export const sweepApi = (request) => ({
  presets: () => request('GET', 'presets'),
  create: (body) => request('POST', 'sweeps', { body }),
  get: (id) => request('GET', `sweeps/${id}`),
  list: () => request('GET', 'sweeps', { params: { limit: 20 } }),
  cancel: (id) => request('POST', `sweeps/${id}/cancel`),
  grid: (id, metric) => request('GET', `sweeps/${id}/grid`, { params: { metric } }),
});

export class SweepSession {
  /**
   * `store`: the sweep page's store (store.js's sweepStore); `api`: `sweepApi(request)` (or a fake); `address`:
   * router.js's Address (`set({ hash })`); `timers`: {setTimeout, clearTimeout}.
   */
  constructor(store, { api, address, timers = globalThis }) {
    Object.assign(this, { store, api, address, timers });
    this.timer = null;
  }

  get state() {
    return this.store.state;
  }

  /** A request failed; `where`: 'form' (said in the form, its fields marked) or 'page' (the banner). */
  failed(error, where = 'page') {
    this.store.emit(SWEEP_EVENTS.problem, { error, where });
  }

  async loadPresets() {
    const presets = await this.api.presets();
    this.store.update(SWEEP_EVENTS.presets, { presets });
  }

  /** Start a sweep of `body` (spec.js's requestBody); a refusal is said in the form. */
  async start(body) {
    this.store.emit(SWEEP_EVENTS.clearErrors);
    let sweep;
    try {
      sweep = await this.api.create(body);
    } catch (err) {
      this.failed(err, 'form');
      return;
    }
    this.address.set({ hash: `#sweep=${sweep.id}` });
    this.follow(sweep);
  }

  /** Open sweep `id` of the server: the form shows how it was defined, the page follows it. */
  async open(id) {
    let sweep;
    try {
      sweep = await this.api.get(id);
    } catch (err) {
      this.failed(err);
      return;
    }
    this.address.set({ hash: `#sweep=${id}` });
    this.follow(sweep, { opened: true });
  }

  /** Put `sweep` on screen and ask it for its progress until it is over (`opened`: the form shows it). */
  follow(sweep, { opened = false } = {}) {
    this.timers.clearTimeout(this.timer);
    this.timer = null;
    this.store.update(SWEEP_EVENTS.sweep, { sweep, grid: null }, { fresh: true, opened });
    if (SWEEP_FINISHED.has(sweep.status)) { this.finished(sweep); return; }
    const tick = async () => {
      this.timer = null;
      try {
        const now = await this.api.get(sweep.id);
        if (this.state.sweep?.id !== sweep.id) return;
        this.store.update(SWEEP_EVENTS.sweep, { sweep: now }, { fresh: false, opened: false });
        if (SWEEP_FINISHED.has(now.status)) { this.finished(now); return; }
      } catch (err) {
        this.failed(err);
      }
      if (this.state.sweep?.id === sweep.id) this.timer = this.timers.setTimeout(tick, POLL_MS);
    };
    this.timer = this.timers.setTimeout(tick, POLL_MS);
  }

  async finished(sweep) {
    this.store.emit(SWEEP_EVENTS.finished, { sweep });
    this.refreshList();
    await this.drawGrid();
  }

  async cancel() {
    const sweep = this.state.sweep;
    if (!sweep) return;
    let now;
    try {
      now = await this.api.cancel(sweep.id);
    } catch (err) {
      this.failed(err);
      return;
    }
    this.follow(now);
  }

  /** Draw `metric` from now on. */
  async metric(metric) {
    this.store.update(SWEEP_EVENTS.metric, { metric });
    await this.drawGrid();
  }

  /** Fetch the grid of the sweep on screen for the metric chosen (a sweep with results only). */
  async drawGrid() {
    const { sweep, metric } = this.state;
    if (!sweep || !sweep.links?.results) return;
    let grid;
    try {
      grid = await this.api.grid(sweep.id, metric);
    } catch (err) {
      this.failed(err);
      return;
    }
    if (this.state.sweep?.id !== sweep.id || this.state.metric !== metric) return; // another asked meanwhile
    this.store.update(SWEEP_EVENTS.grid, { grid });
  }

  async refreshList() {
    let page;
    try {
      page = await this.api.list();
    } catch (err) {
      this.failed(err);
      return;
    }
    this.store.update(SWEEP_EVENTS.list, { list: page.items });
  }

  destroy() {
    this.timers.clearTimeout(this.timer);
    this.timer = null;
  }
}

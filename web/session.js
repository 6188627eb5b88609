// A live run's life on the page, without the page: starting it, the queue of changes sent to it (PATCH), its
// stream, why it waits while queued, pause, stop and restart, and the recording asked for after it ends; also opening finished runs. Everything it learns goes to the
// store under a name; the API, the stream and the clock come in, so the node tests drive it with fakes.

import { RUN_BAD } from './catalog.js';
import { RunData } from './frames.js';
import { fmt } from './plot.js';
import { clone, diffOverrides } from './scenario.js';
import { live } from './store.js';

export const TARGET_POINTS = 10000; // per signal over a whole run: keeps the stream and the charts light
export const PATCH_DELAY_MS = 120; // a dragged slider sends at most one change per this
export const WAIT_POLL_MS = 1000; // a queued run is asked why it waits this often

/** Samples to skip so that a run of `duration` s at `ts` s a sample streams about TARGET_POINTS per signal. */
export const everyFor = (duration, ts) => Math.max(1, Math.ceil(duration / ts / TARGET_POINTS));

/** The charts' and arms' options for a scenario's lanes. */
export function drawOptions(sc, { noiseShowsTrue = true } = {}) {
  const controllers = Object.fromEntries(Object.entries(sc.lanes ?? {}).map(([lane, l]) => [lane, l.controller]));
  const chartOptions = {
    controllers,
    uMax: sc.plant?.u_max ?? null,
    showTrue: sc.disturbance?.where === 'output' || (noiseShowsTrue && (sc.measurement?.noise_std ?? 0) > 0),
  };
  const eta = sc.plant?.eta ?? 1 / 21;
  const armOptions = { controllers, toLink: sc.plant?.output === 'motor' ? (q) => eta * q : (q) => q };
  return { chartOptions, armOptions };
}

export class Session {
  /**
   * `store`: the Store; `api`: api.js's api object (or a fake); `stream(id, every)`: a RunStream-like object
   * ({open, close}) of run `id` whose handlers are given as `stream(id, every, {onFrame, onState})`;
   * `timers`: {setTimeout, clearTimeout}; `now()`: ms.
   */
  constructor(store, { api, stream, timers = globalThis, now = () => Date.now() }) {
    this.store = store;
    this.api = api;
    this.makeStream = stream;
    this.timers = timers;
    this.now = now;
    this.stream = null;
    this.pending = {};
    this.pendingTimer = null;
    this.patching = false; // a PATCH is in flight: the changes meanwhile wait for its answer, merged
    this.waitTimer = null;
  }

  get state() {
    return this.store.state;
  }

  setPhase(phase) {
    this.store.update('phase', { phase });
  }

  /** Something to say about a request that failed: `path` names the control it is about, if any. */
  failed(error, path = null) {
    this.store.emit('problem', { error, path });
  }

  notice(text, soft = false) {
    this.store.emit('notice', { text, soft });
  }

  paceValue(pace = this.state.pace) {
    return pace === 'max' ? this.state.limits.max_realtime_factor ?? 1000 : Number(pace);
  }

  // ---- starting --------------------------------------------------------------------------------------------------

  async start() {
    const s = this.state;
    if (s.phase === 'starting' || live(s.phase) || !s.base) return;
    this.store.emit('clear-errors');
    if (!Object.keys(s.scenario.lanes ?? {}).length) {
      this.failed(new Error('Switch on at least one controller: a run needs a lane.'), 'lanes');
      return;
    }
    this.setPhase('starting');
    // changes still gathered for the run before (a gain moved just before Restart) are in what is sent now: they
    // must not reach the new run a second time, as a change at t = 0
    this.timers.clearTimeout(this.pendingTimer);
    this.pendingTimer = null;
    this.pending = {};
    const sent = clone(s.scenario);
    const sentPace = s.pace;
    let run;
    try {
      run = await this.api.createRun({ preset: s.presetName, overrides: diffOverrides(s.base, sent), mode: 'live',
        realtime_factor: this.paceValue() });
    } catch (err) {
      this.setPhase(s.run?.finished ? 'finished' : 'idle');
      this.failed(err); // (a 401 in class mode: api.js's onTokenRefused brings the join screen back)
      return;
    }
    const sc = run.scenario;
    if (run.links?.viewer) this.store.emit('viewer', { href: run.links.viewer });
    const data = new RunData({ id: run.id, lanes: Object.keys(sc.lanes), status: run.status, duration: sc.duration, ts: sc.ts });
    this.show(data, null, sc, run.links ?? null, null);
    this.openStream(run.id, everyFor(sc.duration, sc.ts));
    this.setPhase('running');
    this.followWait(run);
    // What was changed while the run was being created goes to it now (a queued run takes changes too).
    const missed = Object.fromEntries(Object.entries(diffOverrides(sent, s.scenario))
      .filter(([path]) => !/^lanes\.[^.]+$/.test(path))); // a lane switched on or off joins at the next start
    if (s.pace !== sentPace) missed.realtime_factor = this.paceValue();
    if (Object.keys(missed).length) this.queuePatch(missed);
  }

  /** Put a run (and one to compare) on screen, drawn with the options of scenario `sc`. */
  show(run, compare, sc, links, viewing) {
    const { chartOptions, armOptions } = drawOptions(sc);
    this.store.update('run', { run, compare, chartOptions, armOptions, links, viewing, hidden: new Set(), laneNotes: {},
      cursorIdx: null, dirty: true });
  }

  /** While the run on screen is queued, ask the server why, each second, and tell the store. */
  followWait(run) {
    this.timers.clearTimeout(this.waitTimer);
    const shown = this.state.run;
    const told = (answer) => {
      // the server may know it started before the stream's first samples say so
      if (shown.status === 'queued' && ['running', 'paused'].includes(answer.status)) shown.status = answer.status;
      const waiting = answer.status === 'queued' && answer.waiting ? { ...answer.waiting, at: this.now() } : null;
      this.store.update('waiting', { waiting });
      return answer.status === 'queued';
    };
    const poll = async () => {
      if (this.state.run !== shown || shown.status !== 'queued') {
        this.store.update('waiting', { waiting: null });
        return;
      }
      let again = true;
      try {
        again = told(await this.api.run(shown.id));
      } catch {
        this.store.update('waiting', {}); // the server did not answer: the same reason, counting on
      }
      if (again) this.waitTimer = this.timers.setTimeout(poll, WAIT_POLL_MS);
    };
    if (told(run)) this.waitTimer = this.timers.setTimeout(poll, WAIT_POLL_MS);
  }

  openStream(id, every) {
    this.stream?.close();
    this.stream = this.makeStream(id, every, {
      onFrame: (frame) => {
        const run = this.state.run;
        if (!run || run.id !== id) return;
        run.apply(frame);
        // Pause and resume are this page's own actions (a chunk already on its way may still say 'running').
        if (frame.type === 'end') this.ended();
        this.store.update('frame', { dirty: true });
      },
      onState: (state, detail) => {
        if (state === 'open') this.store.emit('banner', { text: null });
        else if (state === 'reconnecting') {
          this.store.emit('banner', { text: `The connection to the server was lost. Reconnecting in ${detail} s; `
            + 'the charts resume where the run is.' });
        } else if (state === 'refused') this.notice(`The server refused the stream: ${detail}`);
      },
    });
    this.stream.open();
  }

  ended() {
    this.setPhase('finished');
    const run = this.state.run;
    const bad = RUN_BAD.has(run.status);
    const msg = run.message || (run.status === 'stopped' ? `Stopped at t = ${fmt(run.tReached, 3)} s.` : '');
    if (bad || msg) this.notice(`Run ${run.status}${msg ? `: ${msg}` : ''}`, !bad);
    this.store.emit('ended', { run });
    this.linkRecording(run);
  }

  /**
   * The recording is linked once the run has ended and its file is complete. Its worker may still be writing it
   * (longer when it also streams to a viewer), so the run is asked again for a while, less often each time.
   */
  linkRecording(run, tries = 0) {
    this.api.run(run.id).then((done) => {
      if (this.state.run !== run) return;
      this.store.update('links', { links: done.links ?? null });
      if (!done.links?.recording && tries < 8) {
        this.timers.setTimeout(() => this.linkRecording(run, tries + 1), Math.min(250 * 2 ** tries, 2000));
      }
    }).catch(() => {});
  }

  // ---- steering --------------------------------------------------------------------------------------------------

  /**
   * Send `overrides` (dotted paths, and `realtime_factor`) to the live run, gathered for PATCH_DELAY_MS. One PATCH
   * is in flight at a time: what changes meanwhile is merged (the latest value of each path) into the next, sent
   * once the answer is in, so that on a slow network the changes land in order and the last value is the run's.
   */
  queuePatch(overrides) {
    Object.assign(this.pending, overrides);
    if (this.pendingTimer || this.patching) return;
    this.pendingTimer = this.timers.setTimeout(() => this.sendPatch(), PATCH_DELAY_MS);
  }

  async sendPatch() {
    this.pendingTimer = null;
    const overrides = this.pending;
    this.pending = {};
    const run = this.state.run;
    if (!live(this.state.phase) || !run || !Object.keys(overrides).length) return;
    const { realtime_factor: pace, ...rest } = overrides;
    const body = { overrides: rest };
    if (pace !== undefined) body.realtime_factor = pace;
    this.patching = true;
    const sentAt = this.now();
    try {
      const answer = await this.api.patch(run.id, body);
      if (answer?.duration) run.duration = answer.duration;
      if (answer?.event) {
        run.addEvents([answer.event]);
        this.store.update('frame', { dirty: true });
      }
    } catch (err) {
      const paths = Object.keys(rest);
      this.failed(err, paths.length ? paths[0] : 'pace');
    } finally {
      this.patching = false;
      // what changed while it was in flight goes next: once the answer is in, and PATCH_DELAY_MS after this one
      // was sent at the soonest (the PATCHes stay as paced as the changes are gathered)
      if (Object.keys(this.pending).length && !this.pendingTimer) {
        const wait = Math.max(0, PATCH_DELAY_MS - (this.now() - sentAt));
        this.pendingTimer = this.timers.setTimeout(() => this.sendPatch(), wait);
      }
    }
  }

  /** The pace changed on the page: the live run takes it too. */
  pace(pace) {
    this.store.update('pace', { pace });
    if (live(this.state.phase)) this.queuePatch({ realtime_factor: this.paceValue() });
  }

  async pauseOrResume() {
    const { run, phase } = this.state;
    if (!run || run.status === 'queued') return; // (Space too) it pauses once it has started
    try {
      if (phase === 'running') {
        await this.api.pause(run.id);
        this.setPhase('paused');
      } else if (phase === 'paused') {
        await this.api.resume(run.id);
        this.setPhase('running');
      }
    } catch (err) {
      this.failed(err);
    }
  }

  async stop() {
    if (!this.state.run || !live(this.state.phase)) return;
    try {
      await this.api.stop(this.state.run.id);
    } catch (err) {
      this.failed(err);
    }
  }

  /** Stop the live run, wait (at most 5 s) for its end, start again with the settings as they are now. */
  async restart() {
    if (live(this.state.phase)) {
      const id = this.state.run.id;
      await this.stop();
      const deadline = this.now() + 5000;
      while (live(this.state.phase) && this.state.run?.id === id && this.now() < deadline) {
        await new Promise((resolve) => { this.timers.setTimeout(resolve, 50); });
      }
      if (live(this.state.phase)) this.setPhase('finished');
    }
    await this.start();
  }

  // ---- finished runs ---------------------------------------------------------------------------------------------

  async loadFinished(id) {
    const run = await this.api.run(id);
    const table = await this.api.signals(id, { every: everyFor(run.duration, run.scenario?.ts ?? 0.001) });
    return { run, data: RunData.fromSignals(run, table) };
  }

  /** Open a finished run from the history (not while one goes). */
  async open(id) {
    if (live(this.state.phase)) {
      this.notice('A run is going: stop it before opening another one.', true);
      return;
    }
    try {
      const { run, data } = await this.loadFinished(id);
      this.stream?.close();
      this.stream = null;
      const when = new Date(run.created).toLocaleString();
      this.show(data, null, run.scenario, run.links ?? null,
        `Viewing run ${run.name} (${id.slice(0, 6)}), ${run.status}, from ${when}.`);
      this.setPhase('finished');
      this.store.emit('opened', { open: id, overlay: null });
    } catch (err) {
      this.failed(err);
    }
  }

  /** Draw a second finished run dashed beside the one open. */
  async overlay(id) {
    const { run } = this.state;
    if (!run || live(this.state.phase)) {
      this.notice(run ? 'Overlay works on finished runs: stop the live run first.' : 'Open a run first, then overlay another.', true);
      return;
    }
    if (id === run.id) return;
    try {
      const { data } = await this.loadFinished(id);
      this.store.update('run', { compare: data, viewing: `Comparing A = ${run.id.slice(0, 6)} (solid) with B = ${id.slice(0, 6)} (dashed).`,
        dirty: true });
      this.store.emit('opened', { open: run.id, overlay: id });
    } catch (err) {
      this.failed(err);
    }
  }
}


// A live run's life on the page, without the page: starting it, the queue of changes sent to it (PATCH), its
// stream, why it waits while queued, pause, stop and restart, and the recording asked for after it ends; also opening finished runs. Everything it learns goes to the
// store under a name; the API, the stream and the clock come in, so the node tests drive it with fakes.
// Healing: a stream that drops or is refused makes the session ask the server for the run's real state (finished,
// gone, or still going: streamed again), and a server that does not answer is asked for its health, less often each
// time, until it answers ('server-back').

import { ApiError } from './api.js';
import { RIG_SUFFIX, RUN_BAD, RUN_FINISHED, rigTwin } from './catalog.js';
import { EVENTS, STREAM } from './events.js';
import { RunData } from './frames.js';
import { fmt } from './plot.js';
import { clone, diffOverrides } from './scenario.js';
import { live } from './store.js';

export const TARGET_POINTS = 10000; // per signal over a whole run: keeps the stream and the charts light
export const PATCH_DELAY_MS = 120; // a dragged slider sends at most one change per this
export const WAIT_POLL_MS = 1000; // a queued run is asked why it waits this often
// a server that does not answer is asked for its health after these delays, then every last one: the page notices
// it is back within that last delay (and a room of pages asks it a few times a minute, not a few times a second)
export const HEALTH_BACKOFF_MS = [500, 1000, 2000];
export const RESUMES = 3; // a live run whose stream is refused is streamed again this many times, then it is said

/** Samples to skip so that a run of `duration` s at `ts` s a sample streams about TARGET_POINTS per signal. */
export const everyFor = (duration, ts) => Math.max(1, Math.ceil(duration / ts / TARGET_POINTS));

/** Whether the run on screen (RunData) has a lane against a rig: it cannot pause nor change its pace. */
export const hasRig = (run) => Boolean(run?.lanes?.some((lane) => rigTwin(lane)));

/** The charts' and arms' options for a scenario's lanes. */
export function drawOptions(sc, { noiseShowsTrue = true } = {}) {
  const controllers = Object.fromEntries(Object.entries(sc.lanes ?? {}).map(([lane, l]) => [lane, l.controller]));
  // a rig's lane (<lane>_rig) draws the signals of its twin's controller
  for (const [lane, c] of Object.entries({ ...controllers })) controllers[`${lane}${RIG_SUFFIX}`] = c;
  const chartOptions = {
    controllers,
    uMax: sc.plant?.u_max ?? null,
    showTrue: sc.disturbance?.where === 'output' || (noiseShowsTrue && (sc.measurement?.noise_std ?? 0) > 0),
  };
  const eta = sc.plant?.eta ?? 1 / 21;
  const armOptions = { controllers, toLink: sc.plant?.output === 'motor' ? (q) => eta * q : (q) => q };
  return { chartOptions, armOptions };
}

/** The end frame a finished run's GET /api/runs/{id} answer stands for (the stream missed it). */
export function endOf(run) {
  const lanes = Object.entries(run.lanes ?? {});
  return { type: 'end', status: run.status, t_reached: run.t, message: run.message ?? '', events: run.events ?? [],
    metrics: Object.fromEntries(lanes.map(([lane, l]) => [lane, l.metrics])),
    lane_status: Object.fromEntries(lanes.map(([lane, l]) => [lane, { status: l.status, diverged_at: l.diverged_at }])) };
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
    this.watchTimer = null; // the next health check while the server does not answer
    this.watchTries = 0;
    this.backCallers = []; // what to do once it answers again
    this.checking = null; // the run being asked for after its stream dropped
    this.resumes = 0;
    store.on(EVENTS.serverLost, () => this.watchServer());
  }

  get state() {
    return this.store.state;
  }

  setPhase(phase) {
    this.store.update(EVENTS.phase, { phase });
  }

  /** Something to say about a request that failed: `path` names the control it is about, if any. */
  failed(error, path = null) {
    this.store.emit(EVENTS.problem, { error, path });
  }

  notice(text, soft = false) {
    this.store.emit(EVENTS.notice, { text, soft });
  }

  paceValue(pace = this.state.pace) {
    return pace === 'max' ? this.state.limits.max_realtime_factor ?? 1000 : Number(pace);
  }

  // ---- starting --------------------------------------------------------------------------------------------------

  async start() {
    const s = this.state;
    if (s.phase === 'starting' || live(s.phase) || !s.base) return;
    this.store.emit(EVENTS.clearErrors);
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
    this.resumes = 0;
    const sent = clone(s.scenario);
    const sentPace = s.pace;
    let run;
    try {
      // a lane against a rig goes at the rig's pace: real time
      const rig = s.rig && s.scenario.lanes?.[s.rig.lane] ? { ...s.rig } : null;
      run = await this.api.createRun({ preset: s.presetName, overrides: diffOverrides(s.base, sent), mode: 'live',
        realtime_factor: rig ? 1 : this.paceValue(), ...(rig ? { rig } : {}) });
    } catch (err) {
      this.setPhase(s.run?.finished ? 'finished' : 'idle');
      this.failed(err); // (a 401 in class mode: api.js's onTokenRefused brings the join screen back)
      return;
    }
    const sc = run.scenario;
    if (run.links?.viewer) this.store.emit(EVENTS.viewer, { href: run.links.viewer });
    const lanes = [...Object.keys(sc.lanes), ...(run.rig ? [`${run.rig.lane}${RIG_SUFFIX}`] : [])];
    const data = new RunData({ id: run.id, lanes, status: run.status, duration: sc.duration, ts: sc.ts });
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
    this.store.update(EVENTS.run, { run, compare, chartOptions, armOptions, links, viewing, hidden: new Set(), laneNotes: {},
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
      this.store.update(EVENTS.waiting, { waiting });
      return answer.status === 'queued';
    };
    const poll = async () => {
      if (this.state.run !== shown || shown.status !== 'queued') {
        this.store.update(EVENTS.waiting, { waiting: null });
        return;
      }
      let again = true;
      try {
        again = told(await this.api.run(shown.id));
      } catch {
        this.store.update(EVENTS.waiting, {}); // the server did not answer: the same reason, counting on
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
        this.store.update(EVENTS.frame, { dirty: true });
      },
      onState: (state, detail) => {
        if (state === STREAM.open) this.store.emit(EVENTS.banner, { text: null });
        else if (state === STREAM.reconnecting) {
          this.store.emit(EVENTS.banner, { text: `The connection to the server was lost. Reconnecting in ${detail} s; `
            + 'the charts resume where the run is.' });
          if (this.watchTimer === null) this.checkRun(id, every);
        } else if (state === STREAM.refused) this.checkRun(id, every, detail);
      },
    });
    this.stream.open();
  }

  /**
   * The stream of live run `id` dropped (or was refused, `refused`: the reason): ask the server what the run is.
   * Finished: shown as it ended. Gone (404): said, and the page is free. Still going: a dropped stream reconnects
   * by itself; a refused one is opened again (RESUMES times). No answer: the server is watched until it is back.
   */
  async checkRun(id, every, refused = null) {
    const shown = this.state.run;
    if (!shown || shown.id !== id || this.checking === id) return;
    this.checking = id;
    const stale = () => this.state.run !== shown || !live(this.state.phase);
    let answer;
    try {
      answer = await this.api.run(id);
    } catch (err) {
      this.checking = null;
      if (stale()) return;
      if (!(err instanceof ApiError)) {
        this.watchServer(() => this.checkRun(id, every, refused));
      } else if (err.status === 404) {
        this.gone(shown);
      } else {
        this.lost(shown, `The server refused the stream: ${refused ?? err.detail}`);
      }
      return;
    }
    this.checking = null;
    if (stale()) return;
    if (RUN_FINISHED.has(answer.status)) {
      this.stream?.close();
      this.stream = null;
      this.store.emit(EVENTS.banner, { text: null });
      shown.apply(endOf(answer));
      this.store.update(EVENTS.frame, { dirty: true });
      this.ended();
    } else if (refused === null) {
      this.stream?.reconnectNow?.(); // it goes on: its stream need not wait out its back-off
    } else {
      if (this.resumes >= RESUMES) {
        this.lost(shown, `The server refused the stream: ${refused}. The run goes on there (${answer.status}).`);
        return;
      }
      this.resumes += 1;
      const wait = HEALTH_BACKOFF_MS[Math.min(this.resumes - 1, HEALTH_BACKOFF_MS.length - 1)];
      this.timers.setTimeout(() => { if (!stale()) this.openStream(id, every); }, wait);
    }
  }

  /** The run on screen is no longer on the server (a cleared data directory, another server on the port). */
  gone(run) {
    this.stream?.close();
    this.stream = null;
    run.status = 'gone';
    run.message = 'the server no longer has this run';
    this.store.emit(EVENTS.banner, { text: null });
    this.setPhase('finished');
    this.notice(`Run ${run.id.slice(0, 6)} is gone: the server no longer has it. Start a new one.`);
    this.store.emit(EVENTS.ended, { run });
  }

  /** The run's stream cannot be had: the page stops following it, and is free for another. */
  lost(run, text) {
    this.stream?.close();
    this.stream = null;
    this.store.emit(EVENTS.banner, { text: null });
    this.setPhase('finished');
    this.notice(text);
  }

  /**
   * The server does not answer: ask its health after HEALTH_BACKOFF_MS, until it does; then tell the store
   * ('server-back') and call `then` (each caller while it was away), or, with none, let a stream waiting to
   * reconnect try at once.
   */
  watchServer(then = null) {
    if (then) this.backCallers.push(then);
    if (this.watchTimer !== null) return;
    const check = async () => {
      try {
        await this.api.health();
      } catch {
        const wait = HEALTH_BACKOFF_MS[Math.min(this.watchTries++, HEALTH_BACKOFF_MS.length - 1)];
        this.watchTimer = this.timers.setTimeout(check, wait);
        return;
      }
      this.watchTimer = null;
      this.watchTries = 0;
      const callers = this.backCallers;
      this.backCallers = [];
      this.store.emit(EVENTS.serverBack);
      // a run asked for first: its stream reconnects once it is known to go on (a finished one is shown as it is)
      if (callers.length) callers.forEach((fn) => fn());
      else this.stream?.reconnectNow?.();
    };
    this.watchTimer = this.timers.setTimeout(check, HEALTH_BACKOFF_MS[this.watchTries++]);
  }

  ended() {
    this.setPhase('finished');
    const run = this.state.run;
    const bad = RUN_BAD.has(run.status);
    const msg = run.message || (run.status === 'stopped' ? `Stopped at t = ${fmt(run.tReached, 3)} s.` : '');
    if (bad || msg) this.notice(`Run ${run.status}${msg ? `: ${msg}` : ''}`, !bad);
    this.store.emit(EVENTS.ended, { run });
    this.linkRecording(run);
  }

  /**
   * The recording is linked once the run has ended and its file is complete. Its worker may still be writing it
   * (longer when it also streams to a viewer), so the run is asked again for a while, less often each time.
   */
  linkRecording(run, tries = 0) {
    this.api.run(run.id).then((done) => {
      if (this.state.run !== run) return;
      this.store.update(EVENTS.links, { links: done.links ?? null });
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
        this.store.update(EVENTS.frame, { dirty: true });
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
    this.store.update(EVENTS.pace, { pace });
    // (a run against a rig keeps the rig's pace: its clock cannot go faster; the next run takes this one)
    if (live(this.state.phase) && !hasRig(this.state.run)) this.queuePatch({ realtime_factor: this.paceValue() });
  }

  async pauseOrResume() {
    const { run, phase } = this.state;
    if (!run || run.status === 'queued') return; // (Space too) it pauses once it has started
    if (hasRig(run)) {
      this.store.emit(EVENTS.notice, { text: 'A run against a rig cannot pause: the rig\'s clock does not stop. Stop it instead.' });
      return;
    }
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
      this.store.emit(EVENTS.opened, { open: id, overlay: null });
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
      this.store.update(EVENTS.run, { compare: data, viewing: `Comparing A = ${run.id.slice(0, 6)} (solid) with B = ${id.slice(0, 6)} (dashed).`,
        dirty: true });
      this.store.emit(EVENTS.opened, { open: run.id, overlay: id });
    } catch (err) {
      this.failed(err);
    }
  }
}


import assert from 'node:assert/strict';
import { test } from 'node:test';

import { ApiError, NetworkError } from '../api.js';
import { Editor } from '../editor.js';
import { HEALTH_BACKOFF_MS, PATCH_DELAY_MS, RESUMES, Session, WAIT_POLL_MS, everyFor } from '../session.js';
import { initialState, Store } from '../store.js';

/** Timers that run when told: `tick(ms)` advances the clock and fires what is due, in order. */
class Clock {
  constructor() {
    this.t = 0;
    this.due = [];
    this.setTimeout = (fn, ms = 0) => { const id = Symbol('timer'); this.due.push({ id, at: this.t + ms, fn }); return id; };
    this.clearTimeout = (id) => { this.due = this.due.filter((d) => d.id !== id); };
    this.now = () => this.t;
  }

  async tick(ms) {
    const end = this.t + ms;
    for (;;) {
      this.due.sort((a, b) => a.at - b.at);
      const next = this.due[0];
      if (!next || next.at > end) break;
      this.due.shift();
      this.t = next.at;
      next.fn();
      await settle();
    }
    this.t = end;
  }
}

const settle = () => new Promise((resolve) => { setImmediate(resolve); });

const SCENARIO = {
  name: 'demo', duration: 2, ts: 0.001, plant: { u_max: 12, output: 'link' },
  disturbance: { where: 'load', enabled: true }, measurement: { noise_std: 0 },
  lanes: { adrc: { controller: 'adrc', omega: 60, kp: 25, kd: 10 }, mfc: { controller: 'mfc', alpha_hat: 1, kp: 25, kd: 10 } },
};

/** The REST API as the session calls it, recording every call; `run` answers as `runs` says. */
function fakeApi({ createFails = [] } = {}) {
  const calls = [];
  const api = {
    calls,
    status: 'running',
    waiting: null,
    preset: async (name) => { calls.push(['preset', name]); return structuredClone({ ...SCENARIO, name }); },
    createRun: async (body) => {
      calls.push(['createRun', body]);
      const fail = createFails.shift();
      if (fail) throw fail;
      return { id: 'r1', status: api.status, waiting: api.waiting, scenario: structuredClone(SCENARIO), links: {} };
    },
    run: async (id) => { calls.push(['run', id]); return { id, status: api.status, waiting: api.waiting, links: api.links ?? {} }; },
    patch: async (id, body) => { calls.push(['patch', id, body]); return { event: { t: 0.5, sample: 500, overrides: body.overrides } }; },
    pause: async (id) => { calls.push(['pause', id]); },
    resume: async (id) => { calls.push(['resume', id]); },
    stop: async (id) => { calls.push(['stop', id]); },
    health: async () => { calls.push(['health']); return { status: 'ok' }; },
  };
  return api;
}

function setUp(options = {}) {
  const clock = new Clock();
  const store = new Store(initialState());
  const api = fakeApi(options);
  const streams = [];
  const stream = (id, every, handlers) => {
    const s = { id, every, handlers, opened: 0, closed: 0, kicked: 0, open() { this.opened += 1; },
      close() { this.closed += 1; }, reconnectNow() { this.kicked += 1; } };
    streams.push(s);
    return s;
  };
  const events = [];
  for (const name of ['phase', 'run', 'frame', 'waiting', 'problem', 'notice', 'ended', 'links', 'scenario', 'hidden',
    'banner', 'server-back']) {
    store.on(name, (detail) => events.push([name, detail]));
  }
  const session = new Session(store, { api, stream, timers: clock, now: clock.now });
  const editor = new Editor(store, session, { api });
  return { clock, store, api, streams, session, editor, events };
}

test('the store refuses a field it does not declare and names every update', () => {
  const store = new Store();
  const seen = [];
  const off = store.on(['phase', 'run'], (detail, state, name) => seen.push([name, detail, state.phase]));
  store.update('phase', { phase: 'running' });
  store.update('run', { run: null }, { why: 'test' });
  off();
  store.update('phase', { phase: 'idle' });
  assert.deepEqual(seen, [['phase', { phase: 'running' }, 'running'], ['run', { run: null, why: 'test' }, 'running']]);
  assert.throws(() => store.update('phase', { grown: 1 }), /no field grown/);
  assert.equal('grown' in store.state, false);
  // an event name not declared in events.js is refused too, whether updated, told or listened for
  assert.throws(() => store.update('phaze', { phase: 'idle' }), /no event "phaze" \(declare it in events.js\)/);
  assert.throws(() => store.emit('server-gone'), /no event "server-gone"/);
  assert.throws(() => store.on(['phase', 'frames'], () => {}), /no event "frames"/);
  assert.equal(store.state.phase, 'idle');
});

test('a start sends the preset and the overrides, opens the stream and draws the frames it gets', async () => {
  const { store, api, streams, session, editor, events } = setUp();
  await editor.loadPreset('demo');
  editor.change('lanes.adrc.omega', 80);
  await session.start();
  const [, body] = api.calls.find(([name]) => name === 'createRun');
  assert.deepEqual(body, { preset: 'demo', overrides: { 'lanes.adrc.omega': 80 }, mode: 'live', realtime_factor: 1 });
  assert.equal(store.state.phase, 'running');
  assert.deepEqual(streams.map((s) => [s.id, s.every, s.opened]), [['r1', everyFor(2, 0.001), 1]]);
  assert.deepEqual(store.state.run.lanes, ['adrc', 'mfc']);
  const { onFrame } = streams[0].handlers;
  onFrame({ type: 'hello', run: 'r1', status: 'running', lanes: ['adrc', 'mfc'], ts: 0.001, duration: 2 });
  onFrame({ type: 'chunk', k0: 0, t: [0, 0.001], status: 'running', lanes: { adrc: { y: [0, 0.1] }, mfc: { y: [0, 0.2] } } });
  assert.equal(store.state.run.length, 2);
  assert.equal(store.state.dirty, true);
  onFrame({ type: 'end', status: 'completed', t_reached: 0.001 });
  assert.equal(store.state.phase, 'finished');
  assert.deepEqual(events.filter(([n]) => n === 'phase').map(([, d]) => d.phase), ['starting', 'running', 'finished']);
  assert.ok(events.some(([n, d]) => n === 'ended' && d.run === store.state.run));
});

test('changes while a run goes are gathered into one PATCH; a lane the run lacks is not sent', async () => {
  const { clock, api, session, editor, store } = setUp();
  await editor.loadPreset('demo');
  editor.lane('pd', false);
  await session.start();
  for (const v of [70, 80, 90]) editor.change('lanes.adrc.omega', v, { sliding: true });
  editor.change('lanes.pd.kp', 5); // off, and not in the run: kept aside
  session.pace('5');
  assert.equal(api.calls.filter(([n]) => n === 'patch').length, 0);
  await clock.tick(PATCH_DELAY_MS);
  const patches = api.calls.filter(([n]) => n === 'patch');
  assert.deepEqual(patches, [['patch', 'r1', { overrides: { 'lanes.adrc.omega': 90 }, realtime_factor: 5 }]]);
  assert.equal(store.state.run.events.length, 1); // the event the server answered, marked on the run
  assert.equal(store.state.laneStore.pd.kp, 5);
  assert.equal(store.state.scenario.lanes.pd, undefined);
});

test('one PATCH is in flight at a time: the changes meanwhile go next, merged, the last value last', async () => {
  const { clock, api, session, editor } = setUp();
  await editor.loadPreset('demo');
  await session.start();
  const answers = []; // the PATCHes sent, each answered when the test says (a slow network)
  let inFlight = 0;
  let most = 0;
  api.patch = (id, body) => new Promise((resolve) => {
    inFlight += 1;
    most = Math.max(most, inFlight);
    answers.push({ body, answer: () => { inFlight -= 1; resolve({}); } });
  });
  for (let v = 61; v <= 100; v += 1) { // 40 keyboard steps, 40 ms apart, each answer 300 ms away
    editor.change('lanes.adrc.omega', v);
    await clock.tick(40);
    for (const a of answers.filter((x) => !x.done && clock.t - x.sentAt >= 300)) { a.done = true; a.answer(); await settle(); }
    for (const a of answers) a.sentAt ??= clock.t;
  }
  for (let i = 0; i < 20 && answers.some((a) => !a.done); i += 1) {
    for (const a of answers.filter((x) => !x.done)) { a.done = true; a.answer(); await settle(); }
    await clock.tick(PATCH_DELAY_MS);
  }
  assert.equal(most, 1);
  assert.ok(answers.length < 40 && answers.length >= 2, `${answers.length} PATCHes`);
  const sent = answers.map((a) => a.body.overrides['lanes.adrc.omega']);
  assert.deepEqual(sent, [...sent].sort((a, b) => a - b)); // in order
  assert.equal(sent.at(-1), 100); // the last value is the run's
});

test('a rejected change is said at the control it names', async () => {
  const { clock, api, session, editor, events } = setUp();
  api.patch = async () => { throw new ApiError(422, 'lanes.adrc.omega = 9000 is outside 5..1500'); };
  await editor.loadPreset('demo');
  await session.start();
  editor.change('lanes.adrc.omega', 9000);
  await clock.tick(PATCH_DELAY_MS);
  const [, problem] = events.find(([n]) => n === 'problem');
  assert.equal(problem.path, 'lanes.adrc.omega');
  assert.match(problem.error.detail, /9000/);
});

test('a queued run is asked why it waits each second until it starts', async () => {
  const { clock, api, session, editor, store } = setUp();
  api.status = 'queued';
  api.waiting = { reason: 'compiling the kernels', seconds: 3 };
  await editor.loadPreset('demo');
  await session.start();
  assert.deepEqual(store.state.waiting, { reason: 'compiling the kernels', seconds: 3, at: 0 });
  await clock.tick(WAIT_POLL_MS);
  assert.equal(store.state.waiting.at, WAIT_POLL_MS);
  api.status = 'running';
  await clock.tick(WAIT_POLL_MS);
  assert.equal(store.state.waiting, null);
  assert.equal(store.state.run.status, 'running');
  const polls = api.calls.filter(([n]) => n === 'run').length;
  await clock.tick(5 * WAIT_POLL_MS);
  assert.equal(api.calls.filter(([n]) => n === 'run').length, polls, 'no more polls once it runs');
});

test('after the end the recording is asked for until the server links it', async () => {
  const { clock, api, session, editor, store, streams } = setUp();
  await editor.loadPreset('demo');
  await session.start();
  streams[0].handlers.onFrame({ type: 'end', status: 'completed' });
  await settle();
  assert.equal(store.state.links.recording, undefined);
  api.links = { recording: 'api/runs/r1/recording' };
  await clock.tick(250);
  assert.equal(store.state.links.recording, 'api/runs/r1/recording');
  const asked = api.calls.filter(([n]) => n === 'run').length;
  await clock.tick(10_000);
  assert.equal(api.calls.filter(([n]) => n === 'run').length, asked);
});

test('a refused start (401, 403, 429) is said once, not retried, and the page is as before', async () => {
  for (const refusal of [new ApiError(401, 'no valid token'), new ApiError(429, 'live_runs_per_student = 2 reached', 30)]) {
    const { session, editor, store, api, events } = setUp({ createFails: [refusal] });
    await editor.loadPreset('demo');
    await session.start();
    assert.equal(api.calls.filter(([n]) => n === 'createRun').length, 1);
    assert.equal(store.state.phase, 'idle');
    assert.deepEqual(events.filter(([n]) => n === 'problem').map(([, d]) => d.error), [refusal]);
  }
});

test('no lane switched on: no request, the lanes are told why', async () => {
  const { session, editor, api, events } = setUp();
  await editor.loadPreset('demo');
  editor.lane('adrc', false);
  editor.lane('mfc', false);
  await session.start();
  assert.equal(api.calls.some(([n]) => n === 'createRun'), false);
  assert.equal(events.find(([n]) => n === 'problem')[1].path, 'lanes');
});

test('pause, resume and stop go to the run on screen; restart waits for the end', async () => {
  const { clock, session, editor, store, api, streams } = setUp();
  await editor.loadPreset('demo');
  await session.start();
  await session.pauseOrResume();
  assert.equal(store.state.phase, 'paused');
  await session.pauseOrResume();
  assert.equal(store.state.phase, 'running');
  const restarted = session.restart();
  await settle();
  assert.deepEqual(api.calls.filter(([n]) => ['pause', 'resume', 'stop'].includes(n)).map(([n]) => n), ['pause', 'resume', 'stop']);
  streams[0].handlers.onFrame({ type: 'end', status: 'stopped' });
  await clock.tick(50);
  await restarted;
  assert.equal(api.calls.filter(([n]) => n === 'createRun').length, 2);
  assert.equal(streams[0].closed, 1);
});

test('switching a lane of the run off hides it; one the run lacks is noted to join at the next start', async () => {
  const { session, editor, store } = setUp();
  await editor.loadPreset('demo');
  await session.start();
  editor.lane('mfc', false);
  assert.deepEqual([...store.state.hidden], ['mfc']);
  assert.match(store.state.laneNotes.mfc, /^Hidden: the run goes on computing MFC/);
  editor.lane('pd', true);
  assert.match(store.state.laneNotes.pd, /PD was not in this run/);
  editor.lane('mfc', true);
  assert.deepEqual([...store.state.hidden], []);
  assert.ok(store.state.scenario.lanes.pd && store.state.scenario.lanes.mfc);
});

test('a lane the preset lacks starts from the demo, with the preset\'s own gains', async () => {
  const { editor, store } = setUp();
  await editor.loadPreset('demo');
  assert.equal(store.state.laneStore.pd.controller, 'pd');
  assert.equal(store.state.laneStore.pd.kp, SCENARIO.lanes.adrc.kp);
  assert.deepEqual(store.state.placeholder.lanes, ['adrc', 'mfc']);
});

test('a finished run opens from the history, another overlays it; not while a run goes', async () => {
  const { session, editor, store, api, events } = setUp();
  const finishedRun = (id) => ({ id, name: `run ${id}`, status: 'completed', duration: 1, t: 1, created: '2026-01-01T00:00:00Z',
    scenario: structuredClone(SCENARIO), lanes: { adrc: { status: 'completed', metrics: { iae: 0.1 } } }, links: { recording: 'x.rrd' } });
  api.run = async (id) => finishedRun(id);
  api.signals = async (id, params) => {
    api.calls.push(['signals', id, params]);
    return { lanes: { adrc: { t: [0, 0.5, 1], y: [0, 0.2, 0.3] } } };
  };
  await editor.loadPreset('demo');
  await session.open('aaaaaa01');
  assert.equal(store.state.phase, 'finished');
  assert.equal(store.state.run.id, 'aaaaaa01');
  assert.deepEqual(store.state.run.data.adrc.y, [0, 0.2, 0.3]);
  assert.match(store.state.viewing, /^Viewing run run aaaaaa01 \(aaaaaa\), completed, from /);
  assert.equal(store.state.links.recording, 'x.rrd');
  assert.deepEqual(api.calls.find(([n]) => n === 'signals')[2], { every: 1 });
  await session.overlay('bbbbbb02');
  assert.equal(store.state.compare.id, 'bbbbbb02');
  assert.equal(store.state.viewing, 'Comparing A = aaaaaa (solid) with B = bbbbbb (dashed).');
  assert.deepEqual(events.filter(([n]) => n === 'phase').map(([, d]) => d.phase), ['finished']);
  // a live run on screen: neither opens another
  api.run = async (id) => ({ id, status: 'running', links: {} });
  await session.start();
  await session.open('cccccc03');
  await session.overlay('cccccc03');
  assert.equal(store.state.run.id, 'r1');
  const notices = [];
  store.on('notice', ({ text }) => notices.push(text));
  await session.open('cccccc03');
  assert.deepEqual(notices, ['A run is going: stop it before opening another one.']);
});

test('a gain moved just before Restart goes to the new run once, in its scenario, not again as a change', async () => {
  const { clock, session, editor, api, streams } = setUp();
  await editor.loadPreset('demo');
  await session.start();
  editor.change('lanes.mfc.kp', 9); // gathered for the running run: its PATCH is not sent yet
  const restarted = session.restart();
  await settle();
  streams[0].handlers.onFrame({ type: 'end', status: 'stopped' });
  await clock.tick(50);
  await restarted;
  await clock.tick(10 * PATCH_DELAY_MS);
  const created = api.calls.filter(([n]) => n === 'createRun');
  assert.equal(created.length, 2);
  assert.equal(created[1][1].overrides['lanes.mfc.kp'], 9);
  assert.deepEqual(api.calls.filter(([n]) => n === 'patch'), []);
});

// ---- healing: a stream that drops or is refused, a server that goes away ------------------------------------------

const INTERRUPTED = { id: 'r1', status: 'interrupted', t: 0.7, message: 'the server stopped while the run was running',
  lanes: { adrc: { status: 'running', metrics: { iae: 0.5 } } }, events: [], links: {} };

test('a dropped stream of a server that went away: its health is asked less often each time, then the truth', async () => {
  const { clock, store, api, streams, session, editor, events } = setUp();
  await editor.loadPreset('demo');
  await session.start();
  let up = false;
  api.run = async (id) => {
    api.calls.push(['run', id]);
    if (!up) throw new NetworkError('the server does not answer');
    return INTERRUPTED;
  };
  api.health = async () => {
    api.calls.push(['health', clock.t]);
    if (!up) throw new NetworkError('the server does not answer');
    return { status: 'ok' };
  };
  streams[0].handlers.onState('reconnecting', 0.5);
  await settle();
  streams[0].handlers.onState('reconnecting', 1); // the socket's next try: no second watch
  await settle();
  await clock.tick(10000);
  const asked = api.calls.filter(([n]) => n === 'health').map(([, t]) => t);
  const gaps = asked.map((t, i) => t - (i ? asked[i - 1] : 0));
  const last = HEALTH_BACKOFF_MS.at(-1);
  assert.deepEqual(gaps.slice(0, HEALTH_BACKOFF_MS.length), HEALTH_BACKOFF_MS);
  assert.ok(gaps.every((g) => g <= last), `${gaps}`);
  assert.equal(asked.length, HEALTH_BACKOFF_MS.length + Math.floor((10000 - HEALTH_BACKOFF_MS.reduce((a, b) => a + b)) / last));
  assert.equal(store.state.phase, 'running', 'nothing is known yet: the run is as it was');
  up = true;
  const backAt = clock.t;
  await clock.tick(last);
  assert.ok(events.some(([n]) => n === 'server-back'));
  assert.ok(clock.t - backAt <= last);
  assert.equal(store.state.phase, 'finished');
  assert.equal(store.state.run.status, 'interrupted');
  assert.equal(store.state.run.tReached, 0.7);
  assert.deepEqual(store.state.run.metrics, { adrc: { iae: 0.5 } });
  assert.equal(streams[0].closed, 1, 'the stream of a finished run is closed, not reconnected');
  assert.equal(streams[0].kicked, 0);
  assert.ok(events.some(([n, d]) => n === 'notice' && /interrupted: the server stopped/.test(d.text)));
  assert.ok(events.some(([n, d]) => n === 'ended' && d.run === store.state.run));
  assert.deepEqual(events.filter(([n]) => n === 'banner').at(-1)[1], { text: null });
  const healthCalls = api.calls.filter(([n]) => n === 'health').length;
  await clock.tick(10000);
  assert.equal(api.calls.filter(([n]) => n === 'health').length, healthCalls, 'the watch ends once it is back');
});

test('a dropped stream of a run that goes on reconnects at once; a refused one is opened again', async () => {
  const { clock, store, streams, session, editor, events } = setUp();
  await editor.loadPreset('demo');
  await session.start();
  streams[0].handlers.onState('reconnecting', 4);
  await settle();
  assert.equal(streams[0].kicked, 1, 'the server answers: no need to wait out the back-off');
  assert.equal(store.state.phase, 'running');
  streams[0].handlers.onState('refused', 'no ticket');
  await settle();
  assert.equal(streams.length, 1);
  await clock.tick(HEALTH_BACKOFF_MS[0]);
  assert.equal(streams.length, 2, 'streamed again');
  assert.deepEqual([streams[0].closed, streams[1].opened], [1, 1]);
  // refused again and again: after RESUMES tries the page says so and is free for another run
  for (let i = 1; i <= RESUMES; i++) {
    streams.at(-1).handlers.onState('refused', 'no ticket');
    await settle();
    await clock.tick(HEALTH_BACKOFF_MS.at(-1));
  }
  assert.equal(streams.length, RESUMES + 1);
  assert.equal(store.state.phase, 'finished');
  assert.equal(store.state.run.status, 'running', 'as the server says it is');
  assert.match(events.filter(([n]) => n === 'notice').at(-1)[1].text, /refused the stream: no ticket\. The run goes on there \(running\)/);
});

test('a refused stream shows the run as the server has it: finished, gone (404), or refused', async () => {
  for (const [answer, phase, status, said] of [
    [{ ...INTERRUPTED, status: 'completed', message: '' }, 'finished', 'completed', null],
    [new ApiError(404, 'run r1 not found'), 'finished', 'gone', /gone: the server no longer has it/],
    [new ApiError(403, 'not your run'), 'finished', 'running', /refused the stream: not yours/],
  ]) {
    const { store, api, streams, session, editor, events } = setUp();
    await editor.loadPreset('demo');
    await session.start();
    api.run = async () => { if (answer instanceof Error) throw answer; return answer; };
    streams[0].handlers.onState('refused', 'not yours');
    await settle();
    assert.equal(store.state.phase, phase, status);
    assert.equal(store.state.run.status, status);
    assert.equal(streams.length, 1, 'not streamed again');
    assert.equal(streams[0].closed, 1);
    const notices = events.filter(([n]) => n === 'notice').map(([, d]) => d.text);
    if (said) assert.match(notices.join('\n'), said);
    assert.ok(events.some(([n]) => n === 'ended') === (status !== 'running'), status);
  }
});

test('a failed request that finds no server starts the watch; the run list hears it is back', async () => {
  const { clock, store, api, session, events } = setUp();
  let up = false;
  api.health = async () => { api.calls.push(['health']); if (!up) throw new NetworkError('down'); return {}; };
  store.emit('server-lost');
  store.emit('server-lost'); // (a second request failing meanwhile)
  await clock.tick(HEALTH_BACKOFF_MS[0]);
  assert.equal(api.calls.filter(([n]) => n === 'health').length, 1);
  up = true;
  await clock.tick(HEALTH_BACKOFF_MS[1]);
  assert.equal(events.filter(([n]) => n === 'server-back').length, 1);
  assert.equal(session.watchTimer, null);
});

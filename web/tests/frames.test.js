import assert from 'node:assert/strict';
import { test } from 'node:test';

import { eventLabel, RunData } from '../frames.js';
import { fmt } from '../plot.js';

const hello = {
  type: 'hello', run: 'abc', status: 'running', mode: 'live', ts: 0.001, duration: 16, t_reached: 0,
  lanes: ['adrc', 'mfc'], signals: ['t', 'q', 'u'], every: 2, history: true, frame_rate: 30, events: [],
};

function chunk(k0, k1, extra = {}) {
  const ks = [];
  for (let k = k0; k < k1; k++) if (k % 2 === 0) ks.push(k);
  const lane = (scale) => ({ q: ks.map((k) => k * scale), u: ks.map(() => 1) });
  return {
    type: 'chunk', seq: 1, history: false, k0, k1, t: ks.map((k) => k / 1000),
    lanes: { adrc: lane(1), mfc: lane(2) }, metrics: { adrc: { iae: 0.1 }, mfc: { iae: 0.2 } },
    lane_status: { adrc: { status: 'running', diverged_at: null } }, status: 'running', t_reached: k1 / 1000,
    events: [], ...extra,
  };
}

test('hello then chunks append the samples of every lane', () => {
  const run = new RunData();
  assert.equal(run.apply(JSON.stringify(hello)), 'hello');
  assert.deepEqual(run.lanes, ['adrc', 'mfc']);
  run.apply(chunk(0, 10));
  run.apply(chunk(10, 15));
  assert.deepEqual(run.t, [0, 0.002, 0.004, 0.006, 0.008, 0.01, 0.012, 0.014]);
  assert.deepEqual(run.data.mfc.q, [0, 4, 8, 12, 16, 20, 24, 28]);
  assert.equal(run.tReached, 0.015);
  assert.equal(run.metrics.mfc.iae, 0.2);
  assert.equal(run.latest('adrc', 'q'), 14);
});

test('null (nan on the server) stays a gap and a missing lane or signal is filled with nulls', () => {
  const run = new RunData();
  run.apply(hello);
  const c = chunk(0, 4);
  c.lanes.adrc.q[1] = null;
  delete c.lanes.mfc;
  run.apply(c);
  assert.deepEqual(run.data.adrc.q, [0, null]);
  assert.deepEqual(run.data.mfc.u, [null, null]);
  assert.equal(run.latest('adrc', 'q'), 0);
});

test('samples already held are not appended twice (a replayed chunk after a reconnect)', () => {
  const run = new RunData();
  run.apply(hello);
  run.apply(chunk(0, 10));
  run.apply(chunk(6, 14));
  assert.deepEqual(run.data.adrc.q, [0, 2, 4, 6, 8, 10, 12]);
});

test('lost frames break the lines with a row of nulls', () => {
  const run = new RunData();
  run.apply(hello);
  run.apply(chunk(0, 4));
  run.apply(chunk(100, 104, { dropped: { frames: 3, samples: 96 } }));
  assert.deepEqual(run.data.adrc.q, [0, 2, null, 100, 102]);
  assert.equal(run.t.length, 5);
  assert.deepEqual(run.dropped, { frames: 3, samples: 96 });
});

test('events arrive once each, in time order, and end finishes the run', () => {
  const run = new RunData();
  const ev = { t: 2.41, sample: 2410, overrides: { 'lanes.adrc.kp': 20 } };
  run.apply({ ...hello, events: [ev] });
  run.apply(chunk(0, 4, { events: [ev, { t: 1, sample: 1000, overrides: { 'disturbance.enabled': false } }] }));
  assert.deepEqual(run.events.map((e) => e.sample), [1000, 2410]);
  assert.equal(run.finished, false);
  run.apply({ type: 'end', status: 'stopped', t_reached: 3, message: '', metrics: { adrc: { iae: 1 } }, events: [] });
  assert.equal(run.finished, true);
  assert.equal(run.status, 'stopped');
  assert.equal(run.metrics.adrc.iae, 1);
});

test('a hello starts over (a reconnect with history)', () => {
  const run = new RunData();
  run.apply(hello);
  run.apply(chunk(0, 10));
  run.apply(hello);
  assert.equal(run.length, 0);
  run.apply(chunk(0, 4));
  assert.deepEqual(run.data.adrc.q, [0, 2]);
});

test('a finished run from the signals endpoint, with a diverged lane that ends early', () => {
  const run = { id: 'r', status: 'diverged', duration: 1, t: 0.003, scenario: { ts: 0.001 }, events: [],
    lanes: { adrc: { status: 'completed', diverged_at: null, metrics: { iae: 1 } },
      pd: { status: 'diverged', diverged_at: 0.002, metrics: { iae: null } } } };
  const table = { lanes: { adrc: { t: [0, 0.001, 0.002], q: [1, 2, 3] }, pd: { t: [0, 0.001], q: [5, null] } } };
  const data = RunData.fromSignals(run, table);
  assert.deepEqual(data.t, [0, 0.001, 0.002]);
  assert.deepEqual(data.data.pd.q, [5, null, null]);
  assert.equal(data.laneStatus.pd.status, 'diverged');
  assert.equal(data.finished, true);
});

test('labels and numbers for people', () => {
  assert.equal(eventLabel({ 'lanes.adrc.omega': 200, 'disturbance.enabled': false }), 'ADRC ω 200, disturbance off');
  assert.equal(eventLabel({ 'reference.extra.0.amplitude': 0.7 }), 'ref term 2 amplitude 0.7');
  assert.equal(eventLabel({ 'disturbance.extra': [] }), 'd: 1 term');
  assert.equal(eventLabel({ 'disturbance.amplitude': 5 }), 'd amplitude 5');
  assert.equal(fmt(0.000123456), '1.23e-4');
  assert.equal(fmt(1371.234), '1371');
  assert.equal(fmt(null), '–');
});

import assert from 'node:assert/strict';
import { test } from 'node:test';

import { mergePair, reduceColumns, RunData } from '../frames.js';

const SAMPLES = 14; // samples a column: a chart 700 px wide showing 10 s at T_s = 1 ms
const hello = {
  type: 'hello', run: 'abc', status: 'running', mode: 'live', ts: 0.001, duration: 8, t_reached: 0,
  lanes: ['adrc', 'mfc'], signals: ['t', 'y', 'u'], every: 1, history: true, frame_rate: 30, events: [],
  view: { px: 700, window: 10, samples: SAMPLES }, metric_names: ['iae'],
};

/** A seeded random walk with spikes, flat stretches and nan: what a column's extremes must survive. */
function fakeSignal(n, seed) {
  let x = seed;
  const rand = () => { x = (x * 1103515245 + 12345) % 2147483648; return x / 2147483648; };
  const out = [];
  let v = 0;
  for (let k = 0; k < n; k++) {
    v += rand() - 0.5;
    if (rand() < 0.01) out.push(v + 40 * (rand() - 0.5)); // a spike of one sample
    else if (rand() < 0.003) out.push(NaN);
    else out.push(k > 2000 && k < 2300 ? 1.5 : v);
  }
  return out;
}

/** The chunks a reduced stream sends for samples 0 .. n - 1: a history in pieces, then live frames. */
function chunksOf(full, cuts, from = 0) {
  const chunks = [];
  let k0 = from;
  for (const [k1, kind] of cuts) {
    // a history piece: every column it touches, in part at its edges; a live frame: the columns complete at k1,
    // read from the start of the first one (samples before k0 again), the incomplete one left for later; the
    // frame of a run that ended: the incomplete one too
    const live = kind !== 'history';
    const a = live ? Math.floor(k0 / SAMPLES) * SAMPLES : k0;
    const end = kind === 'live' ? Math.floor(k1 / SAMPLES) * SAMPLES : k1;
    const lanes = {};
    let view = { j0: Math.floor(a / SAMPLES), n: 0, samples: SAMPLES };
    for (const lane of hello.lanes) {
      lanes[lane] = {};
      for (const s of ['y', 'u']) {
        const { j0, values } = reduceColumns(full[lane][s].slice(a, Math.max(a, end)), a, SAMPLES);
        lanes[lane][s] = values;
        view = { j0, n: values.length / 2, samples: SAMPLES };
      }
    }
    const last = Object.fromEntries(hello.lanes.map((lane) => [lane, { y: full[lane].y[k1 - 1], u: full[lane].u[k1 - 1] }]));
    chunks.push({ type: 'chunk', history: !live, k0, k1, view, lanes, last, status: 'running', t_reached: k1 / 1000 });
    k0 = k1;
  }
  return chunks;
}

function extremes(values) {
  const finite = values.filter((v) => v !== null && Number.isFinite(v));
  return finite.length ? [Math.min(...finite), Math.max(...finite)] : [null, null];
}

const N = 5003;
const full = { adrc: { y: fakeSignal(N, 1), u: fakeSignal(N, 2) }, mfc: { y: fakeSignal(N, 3), u: fakeSignal(N, 4) } };
// history pieces of odd sizes, then live frames of 33 samples and one of 7 (a lagging client's)
const cuts = [[1000, 'history'], [2345, 'history'], [2400, 'history']];
for (let k = 2433; k < N; k += 33) cuts.push([k, 'live']);
cuts.push([N, 'live'], [N, 'final']);

test('every column held has the min and max of the full data in it', () => {
  const run = new RunData();
  run.apply(hello);
  for (const c of chunksOf(full, cuts)) run.apply(c);
  const columns = Math.ceil(N / SAMPLES);
  assert.equal(run.t.length, 2 * columns);
  for (const lane of hello.lanes) {
    for (const s of ['y', 'u']) {
      for (let j = 0; j < columns; j++) {
        const want = extremes(full[lane][s].slice(j * SAMPLES, (j + 1) * SAMPLES));
        const got = extremes(run.data[lane][s].slice(2 * j, 2 * j + 2));
        assert.deepEqual(got, want, `${lane} ${s} column ${j}`);
      }
    }
  }
  assert.equal(run.latest('mfc', 'u'), full.mfc.u[N - 1]);
});

test('a history sent again changes nothing, and a coarser pixel has the full data\'s extremes too', () => {
  const run = new RunData();
  run.apply(hello);
  for (const c of chunksOf(full, cuts)) run.apply(c);
  const before = JSON.stringify(run.data);
  for (const c of chunksOf(full, cuts)) run.apply(c); // a replay (a reconnect sent to the same data)
  assert.equal(JSON.stringify(run.data), before);
  // the whole run on a chart: a pixel three columns wide; what is drawn there spans the full data's extremes
  const complete = Math.floor((N - 1) / SAMPLES);
  for (let j = 0; j + 3 <= complete; j += 3) {
    const want = extremes(full.adrc.y.slice(j * SAMPLES, (j + 3) * SAMPLES));
    assert.deepEqual(extremes(run.data.adrc.y.slice(2 * j, 2 * j + 6)), want, `pixel at column ${j}`);
  }
});

test('the points keep the order the extremes occurred in, and times inside their column', () => {
  const run = new RunData();
  run.apply(hello);
  for (const c of chunksOf(full, cuts)) run.apply(c);
  const rising = Array.from({ length: 3 * SAMPLES }, (_, k) => k + 1);
  const { values } = reduceColumns(rising, 0, SAMPLES);
  assert.deepEqual(values.slice(0, 2), [1, SAMPLES]); // rising: first, then last
  assert.deepEqual(reduceColumns(rising.map((v) => -v), 0, SAMPLES).values.slice(0, 2), [-1, -SAMPLES]);
  assert.deepEqual(mergePair(5, 1, 0, 3), [5, 0]); // the max held came first, the new min after it
  assert.deepEqual(mergePair(1, 2, 0, 9), [0, 9]);
  assert.deepEqual(mergePair(null, null, 4, 2), [4, 2]);
  for (let i = 1; i < run.t.length; i++) assert.ok(run.t[i] > run.t[i - 1]);
  assert.ok(Math.floor(run.t[2 * 7 + 1] / 0.001 / SAMPLES + 1e-9) === 7);
});

test('dropped columns stay gaps, not lines across them', () => {
  const run = new RunData();
  run.apply(hello);
  run.apply(chunksOf(full, [[140, 'history']])[0]);
  // the frames of samples 140 .. 2099 were dropped: the next one this client gets covers 2100 .. 2800
  run.apply(chunksOf(full, [[2800, 'live']], 2100)[0]);
  assert.equal(run.data.adrc.y[2 * 20], null); // column 20 (samples 280 ..) never came
  assert.notEqual(run.data.adrc.y[2 * 160], null);
  assert.equal(run.t.length, 2 * 200);
});

import assert from 'node:assert/strict';
import { test } from 'node:test';

import { SWEEP_EVENTS } from '../events.js';
import { decodeShare } from '../scenario.js';
import { cellWords, contrast, inkOn, rgbAt, rove, scale, step, VIRIDIS } from '../sweep/heat.js';
import { POLL_MS, SweepSession } from '../sweep/session.js';
import { axisLength, formOf, liveLink, namedFields, progressOf, requestBody, runsLine, sweepOfHash } from '../sweep/spec.js';
import { sweepStore } from '../sweep/store.js';

const BLACK = [0, 0, 0];
const WHITE = [255, 255, 255];

test('the ink of a heat map number is the one of black and white that stands out more, 4.5:1 or more', () => {
  for (let k = 0; k <= 200; k += 1) {
    const fill = rgbAt(k / 200);
    const ink = inkOn(fill);
    const [mine, other] = ink === '#000' ? [BLACK, WHITE] : [WHITE, BLACK];
    assert.ok(contrast(mine, fill) >= 4.5, `t = ${k / 200}: ${ink} on ${fill} is ${contrast(mine, fill).toFixed(2)}:1`);
    assert.ok(contrast(mine, fill) >= contrast(other, fill), `t = ${k / 200}: the other ink stands out more`);
  }
  // the ends of the map are viridis's ends, and t outside [0, 1] is clamped to them
  const hex = (rgb) => `#${rgb.map((c) => c.toString(16).padStart(2, '0')).join('')}`;
  assert.equal(hex(rgbAt(0)), VIRIDIS[0]);
  assert.equal(hex(rgbAt(1)), VIRIDIS.at(-1));
  assert.deepEqual(rgbAt(-3), rgbAt(0));
  assert.deepEqual(rgbAt(7), rgbAt(1));
  assert.equal(inkOn(rgbAt(0)), '#fff');
  assert.equal(inkOn(rgbAt(1)), '#000');
});

const grid = (za, zb = za) => ({ lanes: { adrc: { z: za }, mfc: { z: zb } } });

test('one colour scale for every lane: linear, log past a factor of 100, the middle when flat or empty', () => {
  const lin = scale(grid([[1, 2], [3, null]], [[5, 4], [NaN, 2]]));
  assert.deepEqual([lin.lo, lin.hi, lin.log, lin.empty], [1, 5, false, false]);
  assert.equal(lin.at(1), 0);
  assert.equal(lin.at(3), 0.5);
  assert.equal(lin.at(5), 1);
  const log = scale(grid([[1, 10], [1000, 100]]));
  assert.equal(log.log, true);
  assert.ok(Math.abs(log.at(10) - 1 / 3) < 1e-12);
  assert.equal(scale(grid([[1, -1], [1000, 5]])).log, false); // (a log scale needs values above zero)
  assert.equal(scale(grid([[2, 2]])).at(2), 0.5);
  const none = scale(grid([[null, null]]));
  assert.equal(none.empty, true);
  assert.equal(none.at(0), 0.5);
});

test('a cell says its axis values and its metric, and its spread over the samples', () => {
  const g = { metric: 'iae', samples: 3, axes: [{ path: 'lanes.adrc.omega', values: [100, 200] }, { path: 'plant.J', values: ['a', [1]] }] };
  const data = { z: [[0.123456, null], [2, 3]], low: [[0.1, 0], [1, 2]], high: [[0.2, 0], [3, 4]], cancelled: 1 };
  assert.equal(cellWords(g, data, 0, 0), 'lanes.adrc.omega = 100, plant.J = a: iae 0.123 (0.1 … 0.2)');
  assert.equal(cellWords(g, data, 0, 1), 'lanes.adrc.omega = 100, plant.J = [1]: iae failed or not run');
  assert.equal(cellWords({ ...g, samples: 1 }, { ...data, cancelled: 0 }, 0, 1), 'lanes.adrc.omega = 100, plant.J = [1]: iae failed');
});

test('the arrow keys walk a map, stopping at its edges; the roving tab stop follows the focus', () => {
  assert.deepEqual(step('ArrowRight', 0, 0, 3, 2), [1, 0]);
  assert.deepEqual(step('ArrowRight', 2, 0, 3, 2), [2, 0]);
  assert.deepEqual(step('ArrowUp', 1, 0, 3, 2), [1, 1]);
  assert.deepEqual(step('ArrowUp', 1, 1, 3, 2), [1, 1]);
  assert.deepEqual(step('ArrowDown', 1, 0, 3, 2), [1, 0]);
  assert.deepEqual(step('ArrowLeft', 0, 1, 3, 2), [0, 1]);
  assert.deepEqual(step('End', 0, 1, 3, 2), [2, 1]);
  assert.deepEqual(step('Home', 2, 1, 3, 2), [0, 1]);
  assert.equal(step('Tab', 0, 0, 3, 2), null);
  assert.equal(step('constructor', 0, 0, 3, 2), null);
  let focused = null;
  const cell = (name) => ({ name, tabindex: null, setAttribute(k, v) { this[k] = v; }, focus() { focused = this; } });
  const cells = [[cell('a'), cell('b')], [cell('c'), cell('d')]];
  rove(cells, cells[1][0]);
  assert.equal(focused.name, 'c');
  assert.deepEqual(cells.flat().map((c) => c.tabindex), ['-1', '-1', '0', '-1']);
  rove(cells, cells[0][1]);
  assert.deepEqual(cells.flat().map((c) => c.tabindex), ['-1', '0', '-1', '-1']);
});

test('axis texts: ranges, lists and JSON give their lengths; what cannot be told is left to the server', () => {
  assert.equal(axisLength('50:600:12'), 12);
  assert.equal(axisLength('1e-3:1:5:log'), 5);
  assert.equal(axisLength('1,2,3'), 3);
  assert.equal(axisLength('[1, [2, 3], "x"]'), 3);
  assert.equal(axisLength('[1, 2'), null);
  assert.equal(axisLength('50:600:n'), null);
  assert.equal(axisLength(''), null);
  assert.equal(runsLine([{ values: '1:2:4' }, { values: 'a,b,c' }], 5),
    '12 configuration(s) × 5 sample(s) = 60 runs, each with every lane of the preset');
  assert.equal(runsLine([{ values: '1:2:4' }, { values: '' }]), '');
});

test('the form as a request, and a sweep the server keeps as the form again', () => {
  const axes = [{ path: 'lanes.adrc.omega', values: '100:300:3' }, { path: 'lanes.adrc.n_ext', values: '1,2' }];
  assert.deepEqual(requestBody({ preset: 'C3', duration: ' ', axes, monteCarlo: null, samples: '20', seed: '0' }),
    { preset: 'C3', overrides: {}, axes: ['lanes.adrc.omega=100:300:3', 'lanes.adrc.n_ext=1,2'] });
  assert.deepEqual(requestBody({ preset: 'C3', duration: '0.5', axes: axes.slice(1), monteCarlo: 'plant.J=rel:0.2', samples: '8', seed: '3' }),
    { preset: 'C3', overrides: { duration: 0.5 }, axes: ['lanes.adrc.n_ext=1,2'], monte_carlo: ['plant.J=rel:0.2'], samples: 8, seed: 3 });
  const kept = { preset: 'C1', overrides: { duration: 2 }, samples: 4, seed: 9,
    axes: [{ path: 'lanes.adrc.omega', values: [100, 200] }, { path: 'reference.kind', values: ['step', { a: 1 }] }],
    monte_carlo: [{ path: 'plant.J', distribution: 'uniform', mode: 'rel', spread: 0.3 },
      { path: 'plant.f_c', distribution: 'normal', mode: 'abs', spread: 0.01 }] };
  assert.deepEqual(formOf(kept), { preset: 'C1', duration: 2, samples: '4', seed: '9', mcOpen: true,
    axes: [['lanes.adrc.omega', '100,200'], ['reference.kind', 'step,{"a":1}']],
    monteCarlo: 'plant.J=rel:0.3,plant.f_c=normal:abs:0.01' });
  assert.deepEqual(formOf({ ...kept, overrides: undefined, monte_carlo: [] }).mcOpen, false);
});

test("a server's message marks the axis and the fields it names, and only those", () => {
  const paths = ['lanes.adrc.omega', 'lanes.adrc.n_ext'];
  assert.deepEqual(namedFields("axis lanes.adrc.omega = '50:600': not a range", paths), { axes: ['lanes.adrc.omega'], fields: [] });
  assert.deepEqual(namedFields('samples = 0: must be at least 1; seed: not a number', paths), { axes: [], fields: ['samples', 'seed'] });
  assert.deepEqual(namedFields('Monte Carlo plant.X: no such field', paths), { axes: [], fields: ['monte_carlo'] });
  assert.deepEqual(namedFields('the server is busy', paths), { axes: [], fields: [] });
});

test('a configuration opens in the live view with the preset, the overrides and its axis values', () => {
  const sweep = { preset: 'C3', overrides: { duration: 1 }, axes: [{ path: 'lanes.adrc.omega' }, { path: 'lanes.adrc.n_ext' }] };
  const link = liveLink(sweep, [300, 2]);
  assert.ok(link.startsWith('./#'));
  assert.deepEqual(decodeShare(link.slice(3)), decodeShare(`preset=C3&duration=1&lanes.adrc.omega=300&lanes.adrc.n_ext=2`));
  assert.equal(decodeShare(link.slice(3)).overrides['lanes.adrc.omega'], 300);
  assert.equal(sweepOfHash('#sweep=0123456789abcdef'), '0123456789abcdef');
  assert.equal(sweepOfHash('#sweep=0123'), null);
  assert.equal(sweepOfHash(undefined), null);
  const p = progressOf({ status: 'running', done: 3, total: 0, rate: 12.3456, eta: 75, message: '', backend: 'pool' });
  assert.deepEqual([p.max, p.rate, p.eta, p.message, p.said], [1, '12.3', '1 min 15 s', 'on pool', 'Sweep running: 3 of 0 runs']);
});

// ---- the session, with a fake API and a fake clock --------------------------------------------------------------

function setUp() {
  let t = 0;
  const due = [];
  const clock = {
    setTimeout: (fn, ms) => { const id = Symbol('t'); due.push({ id, at: t + ms, fn }); return id; },
    clearTimeout: (id) => { const i = due.findIndex((d) => d.id === id); if (i >= 0) due.splice(i, 1); },
    async advance(ms) {
      const end = t + ms;
      for (;;) {
        due.sort((a, b) => a.at - b.at);
        if (!due.length || due[0].at > end) break;
        const next = due.shift();
        t = next.at;
        next.fn();
        for (let k = 0; k < 10; k += 1) await Promise.resolve();
      }
      t = end;
    },
    pending: () => due.length,
  };
  const progress = [];
  const calls = [];
  const api = {
    failNext: null,
    answer(name, value) { calls.push(name); if (this.failNext?.[0] === name) { const e = this.failNext[1]; this.failNext = null; return Promise.reject(e); } return Promise.resolve(value); },
    presets() { return this.answer('presets', [{ name: 'C3' }]); },
    create(body) { return this.answer('create', { id: 's1', status: 'running', done: 0, total: 4, body }); },
    get(id) { return this.answer('get', { id, status: 'running', done: 0, total: 4, ...progress.shift() }); },
    cancel(id) { return this.answer('cancel', { id, status: 'cancelling', done: 1, total: 4 }); },
    list() { return this.answer('list', { items: [{ id: 's1' }] }); },
    grid(id, metric) { return this.answer('grid', { id, metric }); },
  };
  const hashes = [];
  const store = sweepStore();
  const events = [];
  for (const name of Object.values(SWEEP_EVENTS)) store.on(name, (detail) => events.push([name, detail]));
  const session = new SweepSession(store, { api, address: { set: ({ hash }) => hashes.push(hash) }, timers: clock });
  return { clock, api, calls, progress, store, events, session, hashes };
}

test('a sweep started is followed until it is over, then its grid and the list are fetched', async () => {
  const { clock, calls, progress, store, events, session, hashes } = setUp();
  progress.push({ done: 2 }, { done: 4, status: 'completed', links: { results: 'x' } });
  await session.start({ preset: 'C3' });
  assert.deepEqual(hashes, ['#sweep=s1']);
  assert.equal(events[0][0], SWEEP_EVENTS.clearErrors);
  assert.deepEqual(events[1], [SWEEP_EVENTS.sweep, { sweep: store.state.sweep, grid: null, fresh: true, opened: false }]);
  await clock.advance(POLL_MS);
  assert.equal(store.state.sweep.done, 2);
  assert.equal(events.filter(([n]) => n === SWEEP_EVENTS.finished).length, 0);
  await clock.advance(POLL_MS);
  assert.equal(store.state.sweep.status, 'completed');
  assert.deepEqual(store.state.grid, { id: 's1', metric: 'iae' });
  assert.deepEqual(store.state.list, [{ id: 's1' }]);
  assert.deepEqual(calls, ['create', 'get', 'get', 'list', 'grid']);
  assert.equal(clock.pending(), 0); // nothing asks any more
  await session.metric('ise');
  assert.deepEqual(store.state.grid, { id: 's1', metric: 'ise' });
});

test('a refused start is said in the form; a failed poll in the page, and the polling goes on', async () => {
  const { clock, api, events, session, hashes, store } = setUp();
  const refused = new Error('axis x: not a range');
  api.failNext = ['create', refused];
  await session.start({});
  assert.deepEqual(events.at(-1), [SWEEP_EVENTS.problem, { error: refused, where: 'form' }]);
  assert.deepEqual(hashes, []);
  await session.start({});
  const lost = new Error('no server');
  api.failNext = ['get', lost];
  await clock.advance(POLL_MS);
  assert.deepEqual(events.at(-1), [SWEEP_EVENTS.problem, { error: lost, where: 'page' }]);
  assert.equal(clock.pending(), 1);
  await clock.advance(POLL_MS);
  assert.equal(store.state.sweep.status, 'running');
  session.destroy();
  assert.equal(clock.pending(), 0);
});

test('a sweep opened fills the form; cancelled, it is followed to its end; another opened stops the first', async () => {
  const { clock, calls, events, session, store } = setUp();
  await session.open('s1');
  assert.deepEqual(events.at(-1)[1].opened, true);
  await session.cancel();
  assert.equal(store.state.sweep.status, 'cancelling');
  assert.equal(clock.pending(), 1); // one poll, not one for each follow
  await session.open('s2');
  await clock.advance(POLL_MS);
  assert.deepEqual(calls, ['get', 'cancel', 'get', 'get']);
  assert.equal(store.state.sweep.id, 's2');
});

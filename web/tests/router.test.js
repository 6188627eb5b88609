import assert from 'node:assert/strict';
import { test } from 'node:test';

import { Address, MAX_PER_WINDOW, MIN_INTERVAL_MS, parseRoute, Router, WINDOW_MS } from '../router.js';
import { decodeShare } from '../scenario.js';

test('routes: a bare share state is the live view; lessons name theirs', () => {
  assert.deepEqual(parseRoute('#preset=C3&lanes.adrc.omega=80'),
    { view: 'live', id: null, share: decodeShare('preset=C3&lanes.adrc.omega=80') });
  assert.equal(parseRoute('').view, 'live');
  assert.deepEqual(parseRoute('#/lessons/eso-bandwidth'), { view: 'lessons', id: 'eso-bandwidth', share: decodeShare('') });
  assert.equal(parseRoute('#/lessons/Not_an_id').id, null);
  assert.equal(parseRoute('#/analysis').view, 'analysis');
  assert.equal(parseRoute('#/sweeps').view, 'sweeps');
  assert.equal(parseRoute('#/live?preset=C1').share.preset, 'C1');
  assert.equal(parseRoute('#/nowhere').view, 'live');
});

function fakes() {
  let t = 0;
  const due = [];
  const calls = [];
  const location = new URL('http://lab.example/index.html');
  const history = { replaceState: (_s, _t, url) => { calls.push([t, url]); location.href = new URL(url, location.href).href; } };
  const timers = {
    setTimeout: (fn, ms) => { const id = Symbol('t'); due.push({ id, at: t + ms, fn }); return id; },
    clearTimeout: (id) => { const i = due.findIndex((d) => d.id === id); if (i >= 0) due.splice(i, 1); },
  };
  const advance = (ms) => {
    const end = t + ms;
    for (;;) {
      due.sort((a, b) => a.at - b.at);
      if (!due.length || due[0].at > end) break;
      const d = due.shift();
      t = d.at;
      d.fn();
    }
    t = end;
  };
  return { location, history, timers, now: () => t, calls, advance };
}

const omegaOf = (f) => decodeShare(f.location.hash.slice(1)).overrides['lanes.adrc.omega'];

/** The most writes in any `windowMs` of `times` (sorted). */
function mostIn(times, windowMs) {
  let most = 0;
  for (let i = 0, j = 0; i < times.length; i++) {
    while (times[i] - times[j] >= windowMs) j++;
    most = Math.max(most, i - j + 1);
  }
  return most;
}

test('a key held on a slider for 30 s writes the address at most once a second; its last value lands', () => {
  const f = fakes();
  const router = new Router(f);
  let omega = 60;
  for (let ms = 0; ms < 30000; ms += 33) { // a key's auto-repeat: a step (input and change) about every 33 ms
    omega += 1;
    router.share({ preset: 'demo', overrides: { 'lanes.adrc.omega': omega } });
    router.flush(); // (the change event of a range moved by a key)
    f.advance(33);
  }
  const times = f.calls.map(([t]) => t);
  for (let i = 1; i < times.length; i++) assert.ok(times[i] - times[i - 1] >= MIN_INTERVAL_MS, `${times[i - 1]} ${times[i]}`);
  assert.ok(times.length <= 30000 / MIN_INTERVAL_MS + 1, `${times.length} writes`);
  assert.ok(times.length >= 30000 / MIN_INTERVAL_MS - 1, `${times.length} writes: the link follows the key`);
  f.advance(MIN_INTERVAL_MS);
  assert.equal(omegaOf(f), omega, 'the last step is in the address');
  const written = f.calls.length;
  f.advance(10 * MIN_INTERVAL_MS);
  assert.equal(f.calls.length, written, 'nothing waits after the last write');
});

test('at most MAX_PER_WINDOW writes in any WINDOW_MS, however short the interval is made', () => {
  const f = fakes();
  const router = new Router({ ...f, pacing: { minIntervalMs: 100 } }); // 300 in 30 s unless the window holds it
  let omega = 0;
  for (let ms = 0; ms < 2 * WINDOW_MS; ms += 20) {
    omega += 1;
    router.share({ preset: 'demo', overrides: { 'lanes.adrc.omega': omega } });
    f.advance(20);
  }
  f.advance(WINDOW_MS);
  const times = f.calls.map(([t]) => t);
  assert.equal(mostIn(times, WINDOW_MS), MAX_PER_WINDOW, `${times.length} writes`);
  assert.equal(omegaOf(f), omega, 'the last value still lands');
  assert.throws(() => new Router({ ...f, pacing: { windowMs: 0 } }), /windowMs = 0, must be a number > 0/);
});

test('one pacer for the share hash and the lesson parameter: written together, once', () => {
  const f = fakes();
  const address = new Address(f);
  const router = new Router({ ...f, address });
  router.share({ preset: 'C1' });
  assert.equal(f.calls.length, 1, 'the first write at once');
  router.share({ preset: 'C2' });
  address.set({ params: { lesson: 'eso-bandwidth' } });
  assert.equal(f.calls.length, 1);
  assert.equal(router.href, 'http://lab.example/index.html?lesson=eso-bandwidth#preset=C2');
  f.advance(MIN_INTERVAL_MS);
  assert.deepEqual(f.calls.slice(1), [[MIN_INTERVAL_MS, '/index.html?lesson=eso-bandwidth#preset=C2']]);
  address.set({ params: { lesson: null } });
  f.advance(MIN_INTERVAL_MS);
  assert.equal(f.location.href, 'http://lab.example/index.html#preset=C2');
  router.share({ preset: 'C2' }); // as it is: no write
  f.advance(MIN_INTERVAL_MS);
  assert.equal(f.calls.length, 3);
});

test('the same state twice is one write; a refusing browser is no error', () => {
  const f = fakes();
  const router = new Router(f);
  router.share({ preset: 'C1' });
  router.share({ preset: 'C1' });
  f.advance(5000);
  assert.equal(f.calls.length, 1);
  f.history.replaceState = () => { throw new Error('SecurityError'); };
  assert.doesNotThrow(() => { router.share({ preset: 'C2' }); f.advance(5000); });
});

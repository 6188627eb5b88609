import assert from 'node:assert/strict';
import { test } from 'node:test';

import { MIN_INTERVAL_MS, parseRoute, Router } from '../router.js';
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
  const location = { hash: '' };
  const history = { replaceState: (_s, _t, url) => { calls.push([t, url]); location.hash = url; } };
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

test('a two-second drag writes the address at most every 250 ms, and its last value on release', () => {
  const f = fakes();
  const router = new Router(f);
  for (let ms = 0; ms < 2000; ms += 16) { // an input event a frame
    router.share({ preset: 'demo', overrides: { 'lanes.adrc.omega': 60 + ms / 16 } }, { now: false });
    f.advance(16);
  }
  const during = f.calls.length;
  assert.ok(during <= 2000 / MIN_INTERVAL_MS + 1, `${during} writes`);
  assert.ok(during >= 2000 / MIN_INTERVAL_MS - 1, `${during} writes: the link follows the drag`);
  for (let i = 1; i < f.calls.length; i++) assert.ok(f.calls[i][0] - f.calls[i - 1][0] >= MIN_INTERVAL_MS);
  router.share({ preset: 'demo', overrides: { 'lanes.adrc.omega': 999 } }, { now: false });
  router.flush(); // the slider released
  assert.equal(decodeShare(f.location.hash).overrides['lanes.adrc.omega'], 999);
  f.advance(1000);
  assert.equal(f.calls.length, during + 1, 'nothing waits after the release');
});

test('a click writes at once; the same state twice is one write; a refusing browser is no error', () => {
  const f = fakes();
  const router = new Router(f);
  router.share({ preset: 'C1' });
  router.share({ preset: 'C1' });
  assert.equal(f.calls.length, 1);
  f.history.replaceState = () => { throw new Error('SecurityError'); };
  assert.doesNotThrow(() => router.share({ preset: 'C2' }));
});

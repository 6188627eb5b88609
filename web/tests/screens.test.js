import assert from 'node:assert/strict';
import { test } from 'node:test';

import { parseRoute, screenOf } from '../router.js';
import { group, Screens } from '../screens.js';

/** A fake view that logs its mount and destroy in `log`. */
const view = (log, name) => { log.push(`mount ${name}`); return { destroy: () => log.push(`destroy ${name}`) }; };

test('showing another screen destroys the views of the one before, the last mounted first', () => {
  const log = [];
  const screens = new Screens({
    live: () => group({ a: view(log, 'a'), b: view(log, 'b') }),
    console: () => group({ c: view(log, 'c') }),
  });
  const live = screens.show('live');
  assert.deepEqual(Object.keys(live.views), ['a', 'b']);
  assert.equal(screens.show('live'), live); // shown already: left as it is
  screens.show('console');
  screens.show('live');
  assert.deepEqual(log, ['mount a', 'mount b', 'destroy b', 'destroy a', 'mount c', 'destroy c', 'mount a', 'mount b']);
  assert.equal(screens.name, 'live');
  screens.destroy();
  assert.deepEqual(log.slice(-2), ['destroy b', 'destroy a']);
  assert.equal(screens.name, null);
  screens.destroy(); // nothing shown: nothing more to destroy
  assert.equal(log.length, 10);
});

test('a view still being mounted is destroyed once it is there; a group is destroyed once', async () => {
  const log = [];
  let arrive;
  const later = new Promise((resolve) => { arrive = resolve; });
  const g = group({ now: view(log, 'now'), later });
  g.destroy();
  g.destroy();
  assert.deepEqual(log, ['mount now', 'destroy now']);
  arrive(view(log, 'later'));
  await later;
  await new Promise((resolve) => { setTimeout(resolve, 0); });
  assert.deepEqual(log, ['mount now', 'destroy now', 'mount later', 'destroy later']);
  // one that fails to mount is nothing to destroy, and no unhandled rejection
  const failing = group({ broken: Promise.reject(new Error('no uPlot')) });
  failing.destroy();
  await new Promise((resolve) => { setTimeout(resolve, 0); });
});

test('the live view, Analysis and a lesson are the dashboard; the sweeps a page of their own', () => {
  for (const hash of ['', '#preset=C3', '#/live', '#/analysis', '#/lessons/eso-bandwidth', '#/nowhere']) {
    assert.equal(screenOf(parseRoute(hash)), 'dashboard', hash);
  }
  assert.equal(screenOf(parseRoute('#/sweeps')), null);
});

test('a screen not declared, or not a function, is an error that names it', () => {
  assert.throws(() => new Screens({ live: {} }), /screen live must be a function/);
  const screens = new Screens({ live: () => group({}) });
  assert.throws(() => screens.show('sweeps'), /no screen "sweeps" \(one of live\)/);
  assert.equal(screens.name, null);
});

import assert from 'node:assert/strict';
import { test } from 'node:test';

import { announcer } from '../announce.js';

/** Timers that run when told: `tick(ms)` advances the clock and fires what is due, in order. */
class Clock {
  constructor() {
    this.t = 0;
    this.due = [];
    this.setTimeout = (fn, ms = 0) => { const id = Symbol('timer'); this.due.push({ id, at: this.t + ms, fn }); return id; };
    this.clearTimeout = (id) => { this.due = this.due.filter((d) => d.id !== id); };
    this.now = () => this.t;
  }

  tick(ms) {
    const end = this.t + ms;
    for (;;) {
      this.due.sort((a, b) => a.at - b.at);
      const next = this.due[0];
      if (!next || next.at > end) break;
      this.due.shift();
      this.t = next.at;
      next.fn();
    }
    this.t = end;
  }
}

/** A region that records every text written to it, with the time of the write. */
function region(clock) {
  const said = [];
  let text = '';
  return {
    said,
    get textContent() { return text; },
    set textContent(v) { text = v; said.push([clock.t, v]); },
  };
}

function setUp(everyMs = 3000) {
  const clock = new Clock();
  const r = region(clock);
  return { clock, r, a: announcer(r, { everyMs, timers: clock, now: clock.now }) };
}

test('the first words are said at once, the same words again are not said', () => {
  const { clock, r, a } = setUp();
  a.say('running: 0 of 10 runs');
  assert.deepEqual(r.said, [[0, 'running: 0 of 10 runs']]);
  clock.tick(5000);
  a.say('running: 0 of 10 runs');
  clock.tick(5000);
  assert.deepEqual(r.said, [[0, 'running: 0 of 10 runs']]);
  assert.equal(clock.due.length, 0);
});

test('updates every 300 ms are said at most once every 3 s, and the last one is said', () => {
  const { clock, r, a } = setUp(3000);
  for (let k = 0; k <= 40; k += 1) { // 12 s of progress, one update every 300 ms
    a.say(`running: ${k} of 40 runs`);
    clock.tick(300);
  }
  clock.tick(10_000);
  const times = r.said.map(([t]) => t);
  for (let k = 1; k < times.length; k += 1) assert.ok(times[k] - times[k - 1] >= 3000, `said at ${times}`);
  assert.equal(r.said[0][1], 'running: 0 of 40 runs');
  assert.equal(r.textContent, 'running: 40 of 40 runs');
  assert.equal(r.said.at(-1)[1], 'running: 40 of 40 runs');
  // 41 updates over 12.3 s: a handful of announcements, not 41
  assert.ok(r.said.length >= 4 && r.said.length <= 6, `said ${r.said.length} times`);
});

test('a change back to the words last said is not said again', () => {
  const { clock, r, a } = setUp(3000);
  a.say('1 of 2 conditions met');
  clock.tick(1000);
  a.say('2 of 2 conditions met');
  clock.tick(500);
  a.say('1 of 2 conditions met');
  clock.tick(5000);
  assert.deepEqual(r.said, [[0, '1 of 2 conditions met']]);
});

test('the words waiting are said when the pause ends, not before', () => {
  const { clock, r, a } = setUp(4000);
  a.say('a');
  clock.tick(1000);
  a.say('b');
  clock.tick(2999);
  assert.equal(r.textContent, 'a');
  clock.tick(1);
  assert.deepEqual(r.said, [[0, 'a'], [4000, 'b']]);
  clock.tick(4500); // a long quiet: the next change is said at once
  a.say('c');
  assert.deepEqual(r.said.at(-1), [8500, 'c']);
});

test('destroy drops what waits', () => {
  const { clock, r, a } = setUp(3000);
  a.say('a');
  a.say('b');
  a.destroy();
  clock.tick(10_000);
  assert.deepEqual(r.said, [[0, 'a']]);
  assert.equal(clock.due.length, 0);
});

test('a region that is not one, or a pause that is not a duration, is refused with what was given', () => {
  assert.throws(() => announcer(null), /region must be an element.*not null/);
  assert.throws(() => announcer({ textContent: '' }, { everyMs: -1 }), /everyMs must be .* not -1/);
  assert.throws(() => announcer({ textContent: '' }, { everyMs: Number.NaN }), /not NaN/);
});

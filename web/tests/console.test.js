import assert from 'node:assert/strict';
import { test } from 'node:test';

import { markPushUsed, pendingPush, PUSH_USED_KEY } from '../classroom.js';
import {
  activity, arrange, ClassFeed, connected, matches, parseMessage, ProgressClock, sparkPoints, Sparks, stuck,
  watchUrl,
} from '../console.js';
import { parseRoute } from '../router.js';

const NOW = Date.parse('2026-12-24T10:00:00Z');
const iso = (msAgo) => new Date(NOW - msAgo).toISOString();

/** A student of the roster as GET /api/classes/{id} gives it. */
const student = (id, name, { live = [], lesson = null, step = null, passed = [], seen = 1000 } = {}) => ({
  id, name, class_id: 'c0ffee00', last_seen: seen === null ? null : iso(seen), live, lesson, step, passed,
});
const run = (id, status, t = 1) => ({ id, status, t, duration: 60, preset: 'demo' });

/** A tick's samples of one lane: `n` samples from `t0` at 0.1 s, e and u made from t. */
const lane = (t0, n) => {
  const t = Array.from({ length: n }, (_, i) => Math.round((t0 + 0.1 * i) * 10) / 10);
  return { t, e: t.map((x) => Math.sin(x)), u: t.map((x) => 2 * Math.cos(x)) };
};

test('connected: seen within 30 s, not after, never for a student not seen', () => {
  assert.equal(connected(student('a', 'Ana', { seen: 29_000 }), NOW), true);
  assert.equal(connected(student('a', 'Ana', { seen: 31_000 }), NOW), false);
  assert.equal(connected(student('a', 'Ana', { seen: null }), NOW), false);
});

test('sparks: ticks are merged per run and lane, in order, repeats dropped, the window kept', () => {
  const sparks = new Sparks({ windowS: 2 });
  sparks.merge({ r1: { status: 'running', t: 0.9, lanes: { adrc: lane(0, 10), mfc: lane(0, 10) } } });
  sparks.merge({ r1: { status: 'running', t: 1.4, lanes: { adrc: lane(1.0, 5) } }, r2: { status: 'paused', t: 3, lanes: {} } });
  const r1 = sparks.get('r1');
  assert.equal(r1.t, 1.4);
  assert.deepEqual(r1.lanes.adrc.t, lane(0, 15).t);
  assert.deepEqual(r1.lanes.adrc.e, lane(0, 15).e);
  assert.equal(r1.lanes.mfc.t.length, 10);
  assert.equal(sparks.get('r2').status, 'paused');
  // a tick sent again (a reconnect) adds nothing; one that overlaps adds only what is new
  sparks.merge({ r1: { status: 'running', t: 1.4, lanes: { adrc: lane(1.0, 5) } } });
  sparks.merge({ r1: { status: 'running', t: 1.9, lanes: { adrc: lane(1.2, 8) } } });
  assert.deepEqual(r1.lanes.adrc.t, lane(0, 20).t);
  // past the window the oldest samples go: the last 2 s stay
  sparks.merge({ r1: { status: 'running', t: 3.4, lanes: { adrc: lane(2.0, 15) } } });
  assert.equal(r1.lanes.adrc.t[0], 1.4);
  assert.equal(r1.lanes.adrc.t.at(-1), 3.4);
  assert.equal(r1.lanes.adrc.t.length, r1.lanes.adrc.u.length);
  sparks.retain(['r2']);
  assert.equal(sparks.get('r1'), null);
  assert.throws(() => sparks.merge({ r3: { lanes: { adrc: { t: [0, 0.1], e: [0], u: [0, 1] } } } }), /one length/);
  assert.throws(() => new Sparks({ windowS: 0 }), /windowS/);
});

test('messages of the class stream are checked; other types pass through to be ignored', () => {
  const c = parseMessage(JSON.stringify({ type: 'class', class: { id: 'c', students: [] } }));
  assert.equal(c.type, 'class');
  assert.equal(parseMessage({ type: 'tick', at: 'x', runs: {} }).type, 'tick');
  assert.equal(parseMessage({ type: 'hello' }).type, 'hello');
  assert.throws(() => parseMessage('{"type": "class"}'), /students/);
  assert.throws(() => parseMessage('{"type": "tick"}'), /runs/);
  assert.throws(() => parseMessage('[1]'), /type/);
  assert.throws(() => parseMessage('not json'), SyntaxError);
});

test('the roster sorted by name, status and progress, and filtered', () => {
  const ana = student('a', 'ana', { live: [run('r1', 'paused')] });
  const ben = student('b', 'Ben', { lesson: 'pd-first', step: 2, passed: ['pd-first'] });
  const cam = student('c', 'Cam', { live: [run('r2', 'running')], lesson: 'pd-first', step: 0 });
  const dee = student('d', 'Dee');
  const all = [dee, cam, ben, ana];
  const ids = (list) => list.map((s) => s.id);
  assert.deepEqual(ids(arrange(all, { sort: 'name' })), ['a', 'b', 'c', 'd']); // case does not matter
  assert.deepEqual(ids(arrange(all, { sort: 'status' })), ['c', 'a', 'b', 'd']);
  assert.deepEqual(ids(arrange(all, { sort: 'progress' })), ['b', 'c', 'a', 'd']);
  assert.deepEqual(ids(arrange(all, { filter: 'not-started' })), ['d']);
  assert.deepEqual(ids(arrange(all, { filter: 'running' })), ['c']);
  assert.deepEqual(ids(arrange(all, { filter: 'passed' })), ['b']);
  assert.deepEqual(all.map((s) => s.id), ['d', 'c', 'b', 'a']); // (the roster itself is left as it was)
  assert.deepEqual(all.map(activity), ['none', 'running', 'passed', 'paused']);
  assert.throws(() => arrange(all, { sort: 'age' }), /sort = "age": not one of name, status, progress/);
  assert.throws(() => arrange(all, { filter: 'late' }), /filter = "late"/);
});

test('stuck: no pass and no change of lesson or step for N minutes, as the console saw it', () => {
  const clock = new ProgressClock();
  const cam = student('c', 'Cam', { lesson: 'pd-first', step: 0 });
  const ben = student('b', 'Ben', { passed: ['pd-first'] });
  clock.observe([cam, ben], NOW);
  const at = (min) => NOW + min * 60_000;
  clock.observe([cam, ben], at(4)); // nothing changed
  assert.equal(stuck(cam, clock, at(4.9), 5), false);
  assert.equal(stuck(cam, clock, at(5), 5), true);
  assert.equal(stuck(ben, clock, at(60), 5), false); // passed: never stuck
  clock.observe([{ ...cam, step: 1 }], at(6)); // a step further: the clock starts again
  assert.equal(matches({ ...cam, step: 1 }, 'stuck', { clock, now: at(10), minutes: 5 }), false);
  assert.equal(matches({ ...cam, step: 1 }, 'stuck', { clock, now: at(11), minutes: 5 }), true);
  assert.equal(stuck(student('x', 'New'), clock, at(60), 5), false); // never seen: not stuck
  assert.throws(() => stuck(cam, clock, NOW, 0), /stuck for: 0 minutes/);
});

test('sparkline points span the box, a flat signal sits in the middle row', () => {
  const pts = sparkPoints([0, 1, 2], [-1, 0, 1], { width: 100, height: 10 }).split(' ');
  assert.deepEqual(pts, ['0.0,10.0', '50.0,5.0', '100.0,0.0']);
  assert.equal(sparkPoints([0, 1], [2, 2], { width: 10, height: 10, lo: -1, hi: 3 }), '0.0,2.5 10.0,2.5');
  assert.equal(sparkPoints([], [], { width: 10, height: 10 }), '');
  assert.equal(sparkPoints([0, 1], [null, Number.NaN], { width: 10, height: 10 }), '');
});

/** Timers that run when told, and a socket that does what the test says. */
class Timers {
  constructor() { this.due = []; this.setTimeout = (fn, ms) => { const id = Symbol('t'); this.due.push({ id, ms, fn }); return id; }; this.clearTimeout = (id) => { this.due = this.due.filter((d) => d.id !== id); }; }
  fire() { const due = this.due; this.due = []; for (const d of due) d.fn(); }
}
class FakeSocket {
  constructor(url) { this.url = url; this.closed = false; }
  close() { this.closed = true; }
}
const settle = () => new Promise((resolve) => { setImmediate(resolve); });

test('the feed: a stream that never opens falls back to polling the roster; one that opens is followed', async () => {
  const timers = new Timers();
  const got = [];
  const modes = [];
  const sockets = [];
  let reads = 0;
  const feed = new ClassFeed({ url: async () => 'ws://h/api/classes/c/watch?ticket=t1', timers,
    socket: (u) => { const s = new FakeSocket(u); sockets.push(s); return s; },
    getClass: async () => { reads += 1; return { id: 'c', students: [], n: reads }; },
    onClass: (c) => got.push(['class', c.n ?? 'stream']), onTick: (r) => got.push(['tick', Object.keys(r)]),
    onMode: (m) => modes.push(m) });
  await feed.start();
  sockets[0].onclose({ code: 1006 }); // refused at the handshake: this server has no class stream
  await settle();
  assert.deepEqual(got, [['class', 1]]);
  timers.fire();
  await settle();
  assert.deepEqual(got, [['class', 1], ['class', 2]]);
  assert.deepEqual(modes, ['polling']);
  assert.equal(sockets.length, 1); // never tried again
  feed.close();
  timers.fire();
  await settle();
  assert.equal(reads, 2);

  const feed2 = new ClassFeed({ url: async () => 'ws://h/w', timers, socket: (u) => { const s = new FakeSocket(u); sockets.push(s); return s; },
    getClass: async () => ({ id: 'c', students: [] }), onClass: (c) => got.push(['class', c.n ?? 'polled']),
    onTick: (r) => got.push(['tick', Object.keys(r)]), onMode: (m) => modes.push(m), onError: (e) => got.push(['error', e.message]) });
  got.length = 0;
  await feed2.start();
  const ws = sockets[1];
  ws.onopen();
  ws.onmessage({ data: JSON.stringify({ type: 'class', class: { id: 'c', students: [], n: 'stream' } }) });
  ws.onmessage({ data: JSON.stringify({ type: 'tick', at: 'x', runs: { r1: { status: 'running', t: 1, lanes: {} } } }) });
  ws.onmessage({ data: '{"type": "tick"}' });
  assert.deepEqual(got, [['class', 'stream'], ['tick', ['r1']], ['error', 'class stream: a "tick" message must carry "runs"']]);
  ws.onclose({ code: 1006 }); // dropped after it had opened: polled meanwhile, tried again later
  await settle();
  assert.deepEqual(got.at(-1), ['class', 'polled']);
  assert.equal(modes.at(-1), 'polling');
  timers.fire();
  await settle();
  assert.equal(sockets.length, 3);
  feed2.close();
  assert.equal(sockets[2].closed, true);
});

test('the class stream URL follows the page (ws or wss) and carries the ticket only', () => {
  assert.equal(watchUrl('https://lab.example/pm1r/', 'c0ffee00', 'tk'), 'wss://lab.example/pm1r/api/classes/c0ffee00/watch?ticket=tk');
  assert.equal(watchUrl('http://10.0.0.2:8000/', 'c0ffee00'), 'ws://10.0.0.2:8000/api/classes/c0ffee00/watch');
});

test('routes: the console and the projector, with a class id or none', () => {
  assert.deepEqual(parseRoute('#/class'), { view: 'class', id: null, share: parseRoute('').share });
  assert.equal(parseRoute('#/class/c0ffee00').id, 'c0ffee00');
  assert.equal(parseRoute('#/spotlight/c0ffee00').view, 'spotlight');
  assert.equal(parseRoute('#/spotlight/../x').id, null);
});

class Storage {
  constructor() { this.items = new Map(); }
  getItem(key) { return this.items.has(key) ? this.items.get(key) : null; }
  setItem(key, value) { this.items.set(key, String(value)); }
}

test('a push is used once per push, by a student only', () => {
  const storage = new Storage();
  const push = { preset: 'C2', overrides: { 'lanes.adrc.omega': 200 }, lesson: null, at: '2026-12-24T10:00:00+00:00' };
  const me = { role: 'student', student: { id: 's1' }, class: { id: 'c0ffee00', push, locked: true } };
  assert.equal(pendingPush(me, storage), push);
  markPushUsed('c0ffee00', push, storage);
  assert.equal(storage.getItem(PUSH_USED_KEY), 'c0ffee00@2026-12-24T10:00:00+00:00');
  assert.equal(pendingPush(me, storage), null);
  const again = { ...push, at: '2026-12-24T10:05:00+00:00' }; // pushed anew (the same scenario): used again
  assert.equal(pendingPush({ ...me, class: { ...me.class, push: again } }, storage), again);
  assert.equal(pendingPush({ ...me, role: 'teacher' }, new Storage()), null);
  assert.equal(pendingPush({ ...me, class: { id: 'c', push: null } }, new Storage()), null);
  assert.equal(pendingPush({ ...me, class: { id: 'c', push: { at: 'x', overrides: {} } } }, new Storage()), null);
});

import assert from 'node:assert/strict';
import { mock, test } from 'node:test';

import { RunStream, streamUrl } from '../socket.js';

test('the stream URL comes from the page location: ws on http, wss on https, under any path prefix', () => {
  assert.equal(streamUrl('http://10.0.0.5:8080/', 'ab12', { history: 'true', every: 2, lanes: null }),
    'ws://10.0.0.5:8080/api/runs/ab12/stream?history=true&every=2');
  assert.equal(streamUrl('https://lab.example.org/pm1r/index.html', 'ab12', { signals: 'q,u' }),
    'wss://lab.example.org/pm1r/api/runs/ab12/stream?signals=q%2Cu');
});

class FakeSocket {
  static made = [];

  constructor(url) {
    this.url = url;
    FakeSocket.made.push(this);
  }

  close(code = 1000) {
    this.onclose?.({ code, reason: '' });
  }
}

test('a dropped stream reconnects with growing delays; an ended one stays closed', () => {
  mock.timers.enable({ apis: ['setTimeout'] });
  globalThis.WebSocket = FakeSocket;
  FakeSocket.made = [];
  const states = [];
  const frames = [];
  const stream = new RunStream('ws://h/api/runs/x/stream', { onFrame: (f) => frames.push(f), onState: (s, d) => states.push([s, d]) });
  stream.open();
  FakeSocket.made[0].onopen();
  FakeSocket.made[0].onmessage({ data: '{"type": "hello"}' });
  FakeSocket.made[0].onmessage({ data: 'not json' });
  FakeSocket.made[0].onclose({ code: 1006, reason: '' });
  assert.deepEqual(states, [['open', undefined], ['reconnecting', 0.5]]);
  mock.timers.tick(500);
  assert.equal(FakeSocket.made.length, 2);
  FakeSocket.made[1].onclose({ code: 1006, reason: '' });
  assert.deepEqual(states.at(-1), ['reconnecting', 1]);
  mock.timers.tick(1000);
  FakeSocket.made[2].onopen();
  FakeSocket.made[2].onmessage({ data: '{"type": "end", "status": "completed"}' });
  FakeSocket.made[2].onclose({ code: 1000, reason: 'completed' });
  assert.deepEqual(states.at(-1), ['closed', undefined]);
  mock.timers.tick(10000);
  assert.equal(FakeSocket.made.length, 3, 'no reconnect after the end');
  assert.deepEqual(frames.map((f) => f.type), ['hello', 'end']);
  mock.timers.reset();
});

test('a refused stream (unknown run, missing token) is reported, not retried', () => {
  mock.timers.enable({ apis: ['setTimeout'] });
  globalThis.WebSocket = FakeSocket;
  FakeSocket.made = [];
  const states = [];
  const stream = new RunStream('ws://h/s', { onFrame: () => {}, onState: (s, d) => states.push([s, d]) });
  stream.open();
  FakeSocket.made[0].onclose({ code: 1008, reason: 'no such run' });
  mock.timers.tick(10000);
  assert.deepEqual(states, [['refused', 'no such run']]);
  assert.equal(FakeSocket.made.length, 1);
  mock.timers.reset();
});

test('a stream whose URL is asked for each connection takes a fresh one every time, and a refused ask is said', async () => {
  mock.timers.enable({ apis: ['setTimeout'] });
  globalThis.WebSocket = FakeSocket;
  FakeSocket.made = [];
  const states = [];
  let asked = 0;
  const stream = new RunStream(async () => `ws://h/s?ticket=t${++asked}`, { onFrame: () => {}, onState: (s, d) => states.push([s, d]) });
  stream.open();
  await new Promise((resolve) => setImmediate(resolve));
  assert.equal(FakeSocket.made[0].url, 'ws://h/s?ticket=t1&format=binary');
  FakeSocket.made[0].onclose({ code: 1006, reason: '' });
  mock.timers.tick(500);
  await new Promise((resolve) => setImmediate(resolve));
  assert.equal(FakeSocket.made[1].url, 'ws://h/s?ticket=t2&format=binary', 'a ticket is used once');
  const refusing = new RunStream(async () => { throw Object.assign(new Error('x'), { status: 401, detail: 'token wrong' }); },
    { onFrame: () => {}, onState: (s, d) => states.push([s, d]) });
  refusing.open();
  await new Promise((resolve) => setImmediate(resolve));
  assert.deepEqual(states.at(-1), ['refused', 'token wrong']);
  assert.equal(FakeSocket.made.length, 2);
  mock.timers.reset();
});

test('a stream waiting to reconnect tries at once when told the server is back, its back-off started over', () => {
  mock.timers.enable({ apis: ['setTimeout'] });
  globalThis.WebSocket = FakeSocket;
  FakeSocket.made = [];
  const states = [];
  const stream = new RunStream('ws://h/s', { onFrame: () => {}, onState: (s, d) => states.push([s, d]) });
  stream.open();
  stream.reconnectNow(); // connected (or connecting): nothing to hurry
  assert.equal(FakeSocket.made.length, 1);
  for (let i = 0; i < 4; i++) {
    FakeSocket.made.at(-1).onclose({ code: 1006, reason: '' });
    mock.timers.tick(states.at(-1)[1] * 1000);
  }
  FakeSocket.made.at(-1).onclose({ code: 1006, reason: '' });
  assert.deepEqual(states.at(-1), ['reconnecting', 5]);
  const before = FakeSocket.made.length;
  stream.reconnectNow();
  assert.equal(FakeSocket.made.length, before + 1, 'no wait for the 5 s');
  mock.timers.tick(5000);
  assert.equal(FakeSocket.made.length, before + 1, 'the timer it replaced does not open a second one');
  FakeSocket.made.at(-1).onclose({ code: 1006, reason: '' });
  assert.deepEqual(states.at(-1), ['reconnecting', 0.5]);
  const old = FakeSocket.made.at(-1);
  stream.close();
  stream.reconnectNow();
  mock.timers.tick(10000);
  assert.equal(FakeSocket.made.at(-1), old, 'a stream the page closed stays closed');
  mock.timers.reset();
});

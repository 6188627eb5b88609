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

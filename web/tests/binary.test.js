// Binary chunk frames (format=binary) decode to what the JSON frame of the same chunk gives: the fixture is made by
// the server's own encoder (server/services/frame_codec.py) in a Python child process, both ways, from one chunk.

import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { existsSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { test } from 'node:test';
import { fileURLToPath } from 'node:url';

import { decodeChunk, DRAWN, RunData } from '../frames.js';
import { RunStream } from '../socket.js';

const REPO = join(dirname(fileURLToPath(import.meta.url)), '..', '..');
const PYTHON = process.env.PM1R_PYTHON
  ?? [join(REPO, '.venv', 'bin', 'python')].find((p) => existsSync(p)) ?? 'python3';

// One chunk of three lanes and the dashboard's signals, every 2nd sample, with nan, inf and values float32 rounds.
const ENCODE = `
import base64, json, sys
import numpy as np
from server.services import frame_codec
signals = sys.argv[1].split(",")
rng = np.random.default_rng(18)
k0, k1, every, ts = 1001, 1067, 2, 0.001
k = np.arange(k0, k1)
k = k[k % every == 0]
t = k * ts
lanes = ["adrc", "mfc", "pd"]
values = rng.normal(0, 10.0 ** rng.integers(-6, 6, (3 * len(signals), 1)), (3 * len(signals), len(k)))
values[1 * len(signals) + signals.index("u"), 3] = np.nan
values[2 * len(signals) + signals.index("y"), :5] = [np.inf, -np.inf, np.nan, 1e-40, 0.1]
tail = {"metrics": {"adrc": {"iae": 0.25}}, "lane_status": {"pd": {"status": "diverged", "diverged_at": 1.02}},
        "status": "running", "t_reached": 1.067, "events": [{"t": 1.01, "sample": 1010, "overrides": {"lanes.adrc.kp": 20}}]}
out = {}
for fmt in frame_codec.FORMATS:
    body = frame_codec.body(fmt, k0, k1, t, lanes, signals, values, tail)
    out[fmt] = (frame_codec.text(body, 7, False, {"frames": 2, "samples": 66}) if fmt == "json" else
                base64.b64encode(frame_codec.binary(body, 7, False, {"frames": 2, "samples": 66})).decode())
print(json.dumps(out))
`;

let made = null;

function fixture() {
  if (made) return made;
  let out;
  try {
    out = execFileSync(PYTHON, ['-c', ENCODE, DRAWN.join(',')], {
      cwd: REPO, env: { ...process.env, PYTHONPATH: REPO }, encoding: 'utf8', timeout: 60_000,
    });
  } catch (err) {
    throw new Error(`the fixture needs the project's Python (${PYTHON}; set PM1R_PYTHON): ${err.message}`);
  }
  const { json, binary } = JSON.parse(out);
  const bytes = Buffer.from(binary, 'base64');
  // an ArrayBuffer of its own, as a WebSocket with binaryType 'arraybuffer' hands it over (offset 0)
  made = { json, binary: bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.length) };
  return made;
}

const hello = {
  type: 'hello', run: 'abc', status: 'running', mode: 'live', ts: 0.001, duration: 16, t_reached: 1.0,
  lanes: ['adrc', 'mfc', 'pd'], signals: ['t', ...DRAWN], every: 2, history: true, frame_rate: 30, events: [],
};

test('a binary chunk from the server encoder decodes to the JSON chunk, signals to float32', () => {
  const { json, binary } = fixture();
  const fromJson = JSON.parse(json);
  const fromBinary = decodeChunk(binary);
  assert.ok(fromBinary.t instanceof Float64Array && fromBinary.lanes.adrc.u instanceof Float32Array);
  const rest = ({ t, lanes, ...others }) => others;
  assert.deepEqual(rest(fromBinary), rest(fromJson));
  assert.deepEqual([...fromBinary.t], fromJson.t);
  assert.equal(fromJson.t.length, 33);
  for (const lane of hello.lanes) {
    assert.deepEqual(Object.keys(fromBinary.lanes[lane]), DRAWN);
    for (const s of DRAWN) {
      const want = fromJson.lanes[lane][s].map((v) => (v === null ? null : Math.fround(v)));
      const got = [...fromBinary.lanes[lane][s]].map((v) => (Number.isFinite(v) ? v : null));
      assert.deepEqual(got, want, `${lane}.${s}`);
    }
  }
});

test('RunData holds the same run from binary frames as from JSON ones', () => {
  const { json, binary } = fixture();
  const a = new RunData();
  const b = new RunData();
  a.apply(hello);
  b.apply(hello);
  assert.equal(a.apply(json), 'chunk');
  assert.equal(b.apply(binary), 'chunk');
  assert.deepEqual(b.t, a.t);
  assert.deepEqual([b.status, b.tReached, b.metrics, b.laneStatus, b.events, b.dropped, b.lastK],
    [a.status, a.tReached, a.metrics, a.laneStatus, a.events, a.dropped, a.lastK]);
  for (const lane of hello.lanes) {
    for (const s of DRAWN) {
      assert.deepEqual(b.data[lane][s], a.data[lane][s].map((v) => (v === null ? null : Math.fround(v))), `${lane}.${s}`);
    }
  }
  assert.equal(a.data.pd.y[0], null); // inf, as null in both
  // a replayed frame (a reconnect's history) adds no samples, binary as JSON (its `dropped` draws one gap row)
  a.apply(json);
  b.apply(binary);
  assert.equal(b.length, a.length);
  assert.equal(a.length, 34);
});

test('the stream asks for binary frames and hands a binary chunk over decoded', () => {
  const made = [];
  globalThis.WebSocket = class { constructor(url) { this.url = url; made.push(this); } close() {} };
  const frames = [];
  const stream = new RunStream('ws://h/api/runs/x/stream?history=true', { onFrame: (f) => frames.push(f) });
  stream.open();
  assert.equal(made[0].url, 'ws://h/api/runs/x/stream?history=true&format=binary');
  assert.equal(made[0].binaryType, 'arraybuffer');
  made[0].onmessage({ data: JSON.stringify(hello) });
  made[0].onmessage({ data: fixture().binary });
  assert.deepEqual(frames.map((f) => f.type), ['hello', 'chunk']);
  assert.deepEqual(frames[1].t, decodeChunk(fixture().binary).t);
  assert.equal(new RunStream('ws://h/s?format=json', { onFrame() {} }).url, 'ws://h/s?format=json');
  assert.equal(new RunStream('ws://h/s', { onFrame() {}, binary: false }).url, 'ws://h/s');
  stream.close();
});

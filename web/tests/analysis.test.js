import assert from 'node:assert/strict';
import { test } from 'node:test';

import { describedLanes, disturbanceInput, frequencies, interpolate } from '../analysis.js';

test('frequencies are log-spaced from 0.1 rad/s to 0.9 of Nyquist', () => {
  const w = frequencies(0.001, 5);
  assert.equal(w.length, 5);
  assert.ok(Math.abs(w[0] - 0.1) < 1e-12);
  assert.ok(Math.abs(w[4] - 0.9 * Math.PI / 0.001) < 1e-9);
  const ratios = w.slice(1).map((v, i) => v / w[i]);
  for (const r of ratios) assert.ok(Math.abs(r - ratios[0]) < 1e-9);
});

test('the disturbance input follows where the first term enters', () => {
  assert.equal(disturbanceInput({ disturbance: { kind: 'sine', where: 'output' } }), 'output_disturbance');
  assert.equal(disturbanceInput({ disturbance: { kind: 'step', where: 'load' } }), 'load_torque');
  assert.equal(disturbanceInput({ disturbance: { kind: 'none', where: 'output', extra: [{ kind: 'sine', where: 'input' }] } }),
    'input_disturbance');
  assert.equal(disturbanceInput({ disturbance: { kind: 'none' } }), 'output_disturbance');
});

test('interpolation is linear in log-log: exact on a power law', () => {
  const w = [1, 10, 100];
  const v = w.map((x) => 3 * x ** 2);
  assert.ok(Math.abs(interpolate(w, v, Math.sqrt(10)) - 3 * 10) < 1e-9);
  assert.ok(Math.abs(interpolate(w, v, 50) - 3 * 2500) < 1e-6);
  assert.equal(interpolate(w, v, 0.5), v[0]);
  assert.equal(interpolate(w, v, 1000), v[2]);
});

test('the linear view judges the scenario\'s lanes, never a rig\'s', () => {
  const scenario = { lanes: { adrc: {}, mfc: {} } };
  const run = { lanes: ['adrc', 'mfc', 'adrc_rig'] };
  assert.deepEqual(describedLanes(run, scenario), ['adrc', 'mfc']);
  assert.deepEqual(describedLanes(run, null), ['adrc', 'mfc', 'adrc_rig']); // (no scenario yet: every lane)
  assert.deepEqual(describedLanes(null, scenario), []);
});

import assert from 'node:assert/strict';
import { test } from 'node:test';

import {
  applyOverrides, decodeShare, diffOverrides, encodeShare, errorField, getPath, setPath,
} from '../scenario.js';

const C2 = {
  name: 'C2', duration: 10, ts: 0.001,
  reference: { kind: 'sine', amplitude: 1, extra: [] },
  disturbance: { kind: 'constant', amplitude: 10, where: 'output', enabled: true, extra: [] },
  lanes: {
    adrc: { controller: 'adrc', omega: 300, beta_hat: 1, n_ext: 1, discretization: 'euler' },
    mfc: { controller: 'mfc', alpha_hat: 1, derivative: 'difference', window: 20 },
  },
};

test('dotted paths read and write nested values and list items', () => {
  assert.equal(getPath(C2, 'lanes.adrc.omega'), 300);
  assert.equal(getPath(C2, 'lanes.pd.kp'), undefined);
  const s = setPath(C2, 'reference.extra.0.amplitude', 0.5);
  assert.deepEqual(s.reference.extra, [{ amplitude: 0.5 }]);
  assert.equal(C2.reference.extra.length, 0, 'setPath copies, the input is unchanged');
  assert.equal(setPath(C2, 'lanes.mfc', null).lanes.mfc, undefined, 'null removes a lane');
});

test('the overrides between a preset and an edited scenario give the edited scenario back', () => {
  let edited = setPath(C2, 'lanes.adrc.omega', 200);
  edited = setPath(edited, 'disturbance.enabled', false);
  edited = setPath(edited, 'lanes.mfc', null);
  edited = setPath(edited, 'lanes.pd', { controller: 'pd', kp: 6, kd: 3 });
  edited = setPath(edited, 'name', 'mine');
  const overrides = diffOverrides(C2, edited);
  assert.deepEqual(overrides, {
    'lanes.adrc.omega': 200,
    'lanes.mfc': null,
    'lanes.pd': { controller: 'pd', kp: 6, kd: 3 },
    'disturbance.enabled': false,
  });
  assert.deepEqual(applyOverrides(C2, overrides), { ...edited, name: 'C2' });
  assert.deepEqual(diffOverrides(C2, C2), {});
});

test('a lane that changes controller is sent whole', () => {
  const edited = setPath(C2, 'lanes.mfc', { controller: 'pd', kp: 1 });
  assert.deepEqual(diffOverrides(C2, edited), { 'lanes.mfc': { controller: 'pd', kp: 1 } });
});

test('an extra term edited in place is one dotted path per leaf; a term added or removed sends the list', () => {
  const demo = setPath(setPath(C2, 'reference.extra', [{ kind: 'constant', amplitude: 0.5 }]),
    'disturbance.extra', [{ kind: 'sine', amplitude: 1.5, frequency: 3, where: 'load' }]);
  const edited = setPath(setPath(demo, 'reference.extra.0.amplitude', 0.7), 'disturbance.extra.0.where', 'input');
  const overrides = diffOverrides(demo, edited);
  assert.deepEqual(overrides, { 'reference.extra.0.amplitude': 0.7, 'disturbance.extra.0.where': 'input' });
  assert.deepEqual(applyOverrides(demo, overrides), edited);
  assert.match(encodeShare({ preset: 'demo', overrides }), /reference\.extra\.0\.amplitude=0\.7/);
  const removed = setPath(demo, 'disturbance.extra', []);
  assert.deepEqual(diffOverrides(demo, removed), { 'disturbance.extra': [] });
  const added = setPath(demo, 'reference.extra', [...demo.reference.extra, { kind: 'sine', amplitude: 0.1 }]);
  assert.deepEqual(diffOverrides(demo, added), { 'reference.extra': added.reference.extra });
  const back = decodeShare(encodeShare({ preset: 'demo', overrides: diffOverrides(demo, added) }));
  assert.deepEqual(applyOverrides(demo, back.overrides), added);
});

test('a share link round-trips the preset, the pace and every override type', () => {
  const share = {
    preset: 'C3-motor', pace: 5,
    overrides: {
      'lanes.adrc.omega': 250.5, 'lanes.adrc.discretization': 'zoh', 'disturbance.enabled': false,
      'lanes.pd': null, 'lanes.mfc': { controller: 'mfc', alpha_hat: 0.25 }, 'measurement.noise_std': 1e-4,
      name: '12', 'disturbance.where': 'load',
    },
  };
  const hash = encodeShare(share);
  assert.match(hash, /^preset=C3-motor&pace=5&/);
  assert.match(hash, /lanes\.adrc\.discretization=zoh/, 'plain strings stay readable');
  assert.match(hash, /lanes\.adrc\.omega=250\.5/);
  assert.deepEqual(decodeShare(`#${hash}`), share);
});

test('a share link ignores keys that are not dotted paths and reads pace=max', () => {
  const got = decodeShare('preset=demo&pace=max&%3Cscript%3E=1&lanes.adrc.kp=20');
  assert.deepEqual(got, { preset: 'demo', pace: 'max', overrides: { 'lanes.adrc.kp': 20 } });
  assert.deepEqual(decodeShare(''), { preset: null, pace: null, overrides: {} });
});

test('the field an API error names', () => {
  assert.equal(errorField('lanes.adrc.omega = 2500.0 rad/s with ts = 0.001 s: the forward-Euler ESO'), 'lanes.adrc.omega');
  assert.equal(errorField('duration = -1: Input should be greater than 0'), 'duration');
  assert.equal(errorField('lanes: cannot add or remove lanes during a run'), 'lanes');
  assert.equal(errorField('run 3f2a is completed (live): only a live run accepts changes'), null);
  assert.equal(errorField(undefined), null);
});

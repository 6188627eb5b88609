import assert from 'node:assert/strict';
import { test } from 'node:test';

import { allowed, lessonFromUrl, loadProgress, saveProgress } from '../lessons.js';

test('a control allows itself and the fields inside it, nothing else', () => {
  const controls = ['lanes.adrc.omega', 'reference.extra'];
  assert.equal(allowed(controls, 'lanes.adrc.omega'), true);
  assert.equal(allowed(controls, 'reference.extra.0.amplitude'), true);
  assert.equal(allowed(controls, 'lanes.adrc.omega_x'), false);
  assert.equal(allowed(controls, 'lanes.adrc'), false);
  assert.equal(allowed(controls, 'preset'), false);
});

test('the lesson of a page address', () => {
  assert.equal(lessonFromUrl('http://h/?lesson=wrong-beta#preset=demo'), 'wrong-beta');
  assert.equal(lessonFromUrl('http://h/#preset=demo'), null);
  assert.equal(lessonFromUrl('http://h/?lesson=%3Cscript%3E'), null);
});

test('progress round-trips through storage and survives bad data', () => {
  const data = new Map();
  const storage = { getItem: (k) => data.get(k) ?? null, setItem: (k, v) => data.set(k, v) };
  assert.deepEqual(loadProgress(storage), {});
  saveProgress({ 'wrong-beta': { passed: true, hints: 1 } }, storage);
  assert.deepEqual(loadProgress(storage), { 'wrong-beta': { passed: true, hints: 1 } });
  data.set('pm1r-lessons', '{not json');
  assert.deepEqual(loadProgress(storage), {});
  data.set('pm1r-lessons', '[1, 2]');
  assert.deepEqual(loadProgress(storage), {});
});

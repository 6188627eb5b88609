import assert from 'node:assert/strict';
import { test } from 'node:test';

import { Editor } from '../editor.js';
import { mergeProgress } from '../lessons.js';
import { initialState, Store } from '../store.js';

test('the server\'s progress is merged with this browser\'s: passed wins, the furthest step wins', () => {
  const local = {
    'wrong-beta': { opened: true, passed: true, hints: 2, step: 1 }, // passed here, not (yet) on the server
    'euler-limit': { opened: true, hints: 1, step: 3 },
    'only-here': { opened: true, solution: true },
  };
  const server = [
    { lesson: 'wrong-beta', step: 0, passed: false, passed_at: null, checks: 2 },
    { lesson: 'euler-limit', step: 1, passed: true, passed_at: '2026-12-24T10:00:00Z', checks: 5 },
    { lesson: 'only-there', step: 2, passed: false, passed_at: null, checks: 1 },
  ];
  const merged = mergeProgress(local, server);
  assert.deepEqual(merged['wrong-beta'], { opened: true, passed: true, hints: 2, step: 1 });
  assert.deepEqual(merged['euler-limit'],
    { opened: true, passed: true, hints: 1, step: 3, passedAt: '2026-12-24T10:00:00Z' });
  assert.deepEqual(merged['only-here'], local['only-here']);
  assert.deepEqual(merged['only-there'], { opened: true, passed: false, step: 2 });
  assert.deepEqual(local['wrong-beta'].step, 1, 'the local progress is not changed in place');
  assert.deepEqual(mergeProgress(local, []), local);
  assert.throws(() => mergeProgress(local, { lesson: 'x' }), /must be a list, not object/);
});

const PRESET = {
  name: 'demo', duration: 8, ts: 0.001,
  disturbance: { enabled: true, kind: 'step', where: 'load', amplitude: 3 },
  lanes: { adrc: { controller: 'adrc', omega: 50, beta_hat: 1 }, mfc: { controller: 'mfc', alpha_hat: 1 } },
};

async function editorWithLesson(controls) {
  const store = new Store(initialState());
  const patches = [];
  const editor = new Editor(store, { queuePatch: (p) => patches.push(p) },
    { api: { preset: async (name) => ({ ...structuredClone(PRESET), name }) } });
  await editor.loadPreset('demo');
  store.update('lesson', { lesson: { id: 'wrong-beta' }, lessonControls: controls });
  return { store, editor, patches };
}

test('the editor refuses every change the open lesson locks, and takes the ones it permits', async () => {
  const { store, editor } = await editorWithLesson(['lanes.adrc.beta_hat', 'disturbance.extra']);
  const before = structuredClone(store.state.scenario);
  assert.equal(editor.change('lanes.adrc.omega', 80), false);
  assert.equal(editor.change('disturbance.enabled', false), false);
  assert.equal(editor.change('duration', 20), false);
  assert.equal(editor.lane('mfc', false), false);
  assert.deepEqual(store.state.scenario, before);
  await assert.rejects(editor.loadPreset('C2'), /preset is locked by the lesson: leave the lesson to load C2/);
  assert.equal(store.state.presetName, 'demo');
  assert.equal(editor.change('lanes.adrc.beta_hat', 1.3), true);
  assert.equal(editor.change('disturbance.extra', [{ kind: 'none' }]), true);
  assert.equal(store.state.scenario.lanes.adrc.beta_hat, 1.3);
  assert.deepEqual(store.state.scenario.disturbance.extra, [{ kind: 'none' }]);
  // the lesson closed: everything moves again
  store.update('lesson', { lesson: null, lessonControls: null });
  assert.equal(editor.change('lanes.adrc.omega', 80), true);
  assert.equal(editor.lane('mfc', false), true);
  assert.equal(store.state.scenario.lanes.adrc.omega, 80);
  assert.equal(store.state.scenario.lanes.mfc ?? null, null); // (switched off)
  await editor.loadPreset('C2');
  assert.equal(store.state.presetName, 'C2');
});

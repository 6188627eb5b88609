import assert from 'node:assert/strict';
import { test } from 'node:test';

import { fromPos, LANE_PARAMS, POS, SCENARIO_FIELDS, termField, toPos, valueText } from '../fields.js';

const sliders = [...Object.values(LANE_PARAMS).flat(), ...Object.values(SCENARIO_FIELDS).flat()]
  .filter((f) => f.kind !== 'select');

test('every slider spans its field from min to max, and a position read back is the same position', () => {
  for (const f of sliders) {
    assert.ok(f.min < f.max, f.key ?? f.path);
    assert.equal(toPos(f, f.min), 0);
    assert.equal(toPos(f, f.max), POS);
    assert.equal(toPos(f, f.max * 10 + 1), POS, 'values beyond the range sit at its end');
    for (const pos of [0, 1, 250, 500, 999, POS]) {
      const v = fromPos(f, pos);
      assert.ok(v >= f.min - 1e-9 && v <= f.max + 1e-9, `${f.key ?? f.path} at ${pos}: ${v}`);
      if (!f.int) assert.ok(Math.abs(toPos(f, v) - pos) <= 1, `${f.key ?? f.path}: ${pos} -> ${v} -> ${toPos(f, v)}`);
    }
  }
});

test('a log slider puts the geometric mean in the middle; integers stay integers', () => {
  const omega = LANE_PARAMS.adrc.find((p) => p.key === 'omega');
  assert.equal(omega.scale, 'log');
  assert.equal(toPos(omega, Math.sqrt(omega.min * omega.max)), POS / 2);
  const window = LANE_PARAMS.mfc.find((p) => p.key === 'window');
  for (let pos = 0; pos <= POS; pos += 37) assert.ok(Number.isInteger(fromPos(window, pos)));
});

test('the fields of an extra term are the main term\'s, at the term\'s path', () => {
  const f = termField('disturbance', 1, 'amplitude');
  const main = SCENARIO_FIELDS.disturbance.find((m) => m.path === 'disturbance.amplitude');
  assert.equal(f.path, 'disturbance.extra.1.amplitude');
  assert.deepEqual([f.min, f.max, f.unit], [main.min, main.max, main.unit]);
});

test('a slider says its value and unit, not its position', () => {
  const f = LANE_PARAMS.adrc.find((x) => x.key === 'omega');
  const pos = 595;
  const v = fromPos(f, pos);
  assert.equal(valueText(v, 'rad/s'), `${v} rad/s`);
  assert.notEqual(valueText(v, 'rad/s'), String(pos));
  assert.equal(valueText(0.1 + 0.2, 'V'), '0.3 V');
  assert.equal(valueText(12, ''), '12');
  assert.equal(valueText(null, 'V'), 'not set');
});

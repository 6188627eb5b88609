import assert from 'node:assert/strict';
import { test } from 'node:test';

import { LANE_PARAMS } from '../fields.js';
import { slimCsv } from '../views/identify.js';
import { searchSpace } from '../views/tune.js';

test('a record keeps only the columns the fit reads, each value as it was', () => {
  const text = 't,lane,q_ref,u,y,q,d_hat\n0,adrc,0.1,8.0645161290322580,0,0,1e-9\n0.001,adrc,0.1,7.5,2.49e-07,3e-07,2\n';
  assert.equal(slimCsv(text), 't,lane,u,y,q\n0,adrc,8.0645161290322580,0,0\n0.001,adrc,7.5,2.49e-07,3e-07');
  assert.equal(slimCsv('time,V,Q\n0,1,2\n'), 'time,V,Q\n0,1,2\n'); // (the aliases, any case: nothing to drop)
  assert.equal(slimCsv('t,u,y\r\n0,1,2\r\n'), 't,u,y\r\n0,1,2\r\n');
});

test("a tune searches each controller's gains over their sliders' ranges", () => {
  const adrc = searchSpace('adrc', 'adrc');
  assert.deepEqual(Object.keys(adrc), ['lanes.adrc.omega', 'lanes.adrc.kp', 'lanes.adrc.kd']);
  const omega = LANE_PARAMS.adrc.find((f) => f.key === 'omega');
  assert.deepEqual(adrc['lanes.adrc.omega'], [omega.min, omega.max]);
  const kp = LANE_PARAMS.adrc.find((f) => f.key === 'kp');
  assert.deepEqual(adrc['lanes.adrc.kp'], [kp.max / 400, kp.max]); // (a range from 0 starts above it)
  assert.deepEqual(Object.keys(searchSpace('slow', 'pd')), ['lanes.slow.kp', 'lanes.slow.kd', 'lanes.slow.ki']);
  assert.deepEqual(Object.keys(searchSpace('mfc', 'mfc')), ['lanes.mfc.alpha_hat', 'lanes.mfc.kp', 'lanes.mfc.kd']);
  assert.deepEqual(searchSpace('x', 'nothing'), {});
});

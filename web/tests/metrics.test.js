import assert from 'node:assert/strict';
import { test } from 'node:test';

import { RunData } from '../frames.js';
import { summaryLine } from '../metrics.js';

function runWith(metrics, extra = {}) {
  const run = new RunData({ id: 'r', lanes: Object.keys(metrics), status: 'running', duration: 16 });
  run.metrics = Object.fromEntries(Object.entries(metrics).map(([lane, iae]) => [lane, { iae }]));
  run.tReached = 4.2;
  return Object.assign(run, extra);
}

test('the summary ranks the lanes by the tracking index, lowest first, and says how far the run is', () => {
  const line = summaryLine(runWith({ mfc: 0.31, adrc: 0.12, pd: 0.9 }));
  assert.match(line, /^t = 4\.2 of 16 s\./);
  const order = ['ADRC', 'MFC', 'PD'].map((name) => line.indexOf(name));
  assert.ok(order.every((at) => at > 0) && order[0] < order[1] && order[1] < order[2], line);
  assert.match(line, /ADRC tracks best\.$/);
});

test('a finished run says its status; a diverged lane says when; hidden lanes are left out', () => {
  const run = runWith({ adrc: 0.5, mfc: 0.2 }, { status: 'completed', laneStatus: { adrc: { status: 'diverged', diverged_at: 1.25 } } });
  const line = summaryLine(run, new Set());
  assert.match(line, /^Run completed at t = 4\.2 s\./);
  assert.match(line, /ADRC 0\.5 \(diverged at 1\.25 s\)/);
  const one = summaryLine(run, new Set(['mfc']));
  assert.ok(!one.includes('MFC') && !one.includes('tracks best'), one);
});

test('before any data the summary says so', () => {
  assert.equal(summaryLine(null), 'No run yet: the charts are empty.');
  assert.match(summaryLine(runWith({})), /no lane has data yet/);
});

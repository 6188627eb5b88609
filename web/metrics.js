// The metrics table: one row per lane, the numbers sim_core computes over the samples so far (the README's Server section),
// the best of each column in bold.

import { LANE_COLORS, LANE_TITLES } from './controls.js';
import { fmt } from './frames.js';
import { escapeHtml } from './history.js';

export const COLUMNS = [
  { key: 'iae', label: 'IAE', unit: 'rad s', title: 'integral of |q_ref − y|: the paper\'s tracking index' },
  { key: 'iae_true', label: 'IAE true', unit: 'rad s', title: 'integral of |q_ref − q|: where the link really is' },
  { key: 'ise', label: 'ISE', unit: 'V² s', title: 'integral of u²: the paper\'s control effort index' },
  { key: 'energy', label: 'energy', unit: 'J', title: 'electrical energy delivered to the motor' },
  { key: 'max_e', label: 'max |e|', unit: 'rad', title: 'largest error after the settling time' },
  { key: 'sat_frac', label: 'saturated', unit: '%', title: 'share of the time the voltage sits at its limit', scale: 100 },
];

/** One row per lane of each run, except the lanes in `hidden` (switched off on the page). */
export function renderMetrics(root, runs, hidden = new Set()) {
  const rows = [];
  runs = runs.filter(Boolean);
  runs.forEach((run, r) => {
    for (const lane of run.lanes) {
      if (hidden.has(lane)) continue;
      rows.push({ tag: runs.length > 1 ? `${'AB'[r]} ` : '', lane, m: run.metrics?.[lane] ?? {}, st: run.laneStatus?.[lane] ?? {} });
    }
  });
  const best = {};
  for (const c of COLUMNS) {
    const values = rows.map((row) => row.m[c.key]).filter((v) => typeof v === 'number');
    best[c.key] = values.length > 1 ? Math.min(...values) : null;
  }
  const table = document.createElement('table');
  table.className = 'metrics';
  table.innerHTML = `<thead><tr><th scope="col">lane</th>${COLUMNS.map((c) =>
    `<th scope="col" title="${c.title}">${c.label}<span class="unit">${c.unit}</span></th>`).join('')}</tr></thead>`;
  const body = document.createElement('tbody');
  for (const row of rows) {
    const tr = document.createElement('tr');
    tr.dataset.lane = row.lane;
    const diverged = row.st.status === 'diverged';
    tr.innerHTML = `<th scope="row"><span class="swatch" style="background:${LANE_COLORS[row.lane] ?? '#7f7f7f'}"></span>${row.tag}${escapeHtml(LANE_TITLES[row.lane] ?? row.lane)}${
      diverged ? ` <span class="bad">diverged at ${fmt(row.st.diverged_at, 3)} s</span>` : ''}</th>${COLUMNS.map((c) => {
      const v = row.m[c.key];
      const shown = typeof v === 'number' ? fmt(v * (c.scale ?? 1)) : '–';
      return `<td data-key="${c.key}"${v === best[c.key] && v !== null ? ' class="best"' : ''}>${shown}</td>`;
    }).join('')}`;
    body.append(tr);
  }
  const empty = runs.length ? 'Every lane of this run is switched off.' : 'Start a run to see its metrics.';
  if (!rows.length) body.innerHTML = `<tr><td colspan="${COLUMNS.length + 1}" class="empty">${empty}</td></tr>`;
  table.append(body);
  root.replaceChildren(table);
}

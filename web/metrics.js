// The metrics table: one row per lane, the numbers sim_core computes over the samples so far (the README's Server
// section), the best of each column in bold. The table is built when its rows change and patched in place as the
// numbers come in, so a screen reader is not handed a new table many times a second.

import { laneColor, laneTitle, METRICS } from './catalog.js';
import { el, setText } from './dom.js';
import { fmt } from './plot.js';

/** The rows of the table: one per lane of each run, except the lanes in `hidden` (switched off on the page). */
export function metricRows(runs, hidden = new Set()) {
  const rows = [];
  runs = runs.filter(Boolean);
  runs.forEach((run, r) => {
    for (const lane of run.lanes) {
      if (hidden.has(lane)) continue;
      rows.push({ tag: runs.length > 1 ? `${'AB'[r]} ` : '', lane, m: run.metrics?.[lane] ?? {}, st: run.laneStatus?.[lane] ?? {} });
    }
  });
  return rows;
}

/** Each column's smallest value when more than one row has it (the best: every metric is a cost). */
export function bestOf(rows) {
  const best = {};
  for (const c of METRICS) {
    const values = rows.map((row) => row.m[c.key]).filter((v) => typeof v === 'number');
    best[c.key] = values.length > 1 ? Math.min(...values) : null;
  }
  return best;
}

const rowHead = (row) => {
  const diverged = row.st.status === 'diverged';
  return [el('span', { className: 'swatch', style: `background:${laneColor(row.lane)}` }), `${row.tag}${laneTitle(row.lane)}`,
    diverged ? ' ' : null, diverged ? el('span', { className: 'bad', text: `diverged at ${fmt(row.st.diverged_at, 3)} s` }) : null];
};

export class MetricsTable {
  constructor(root) {
    this.root = root;
    this.shape = null; // what the rows are (lanes, tags, diverged): the table is rebuilt when it changes
    this.cells = [];
    this.builds = 0;
  }

  /** Show `runs` (the run on screen and the one overlaid), without the lanes in `hidden`. */
  show(runs, hidden = new Set()) {
    const rows = metricRows(runs, hidden);
    const shape = JSON.stringify([runs.filter(Boolean).length, rows.map((r) => [r.tag, r.lane, r.st.status, r.st.diverged_at])]);
    if (shape !== this.shape) this.build(rows, runs.some(Boolean), shape);
    const best = bestOf(rows);
    rows.forEach((row, i) => {
      for (const [k, c] of METRICS.entries()) {
        const td = this.cells[i][k];
        const v = row.m[c.key];
        setText(td, typeof v === 'number' ? fmt(v * (c.scale ?? 1)) : '–');
        td.classList.toggle('best', v === best[c.key] && v !== null);
      }
    });
  }

  build(rows, anyRun, shape) {
    this.shape = shape;
    this.builds += 1;
    const head = el('tr', {}, [el('th', { scope: 'col', text: 'lane' }), ...METRICS.map((c) =>
      el('th', { scope: 'col', title: c.title }, [c.label, el('span', { className: 'unit', text: c.unit })]))]);
    this.cells = rows.map(() => METRICS.map((c) => el('td', { 'data-key': c.key })));
    const body = el('tbody', {}, rows.map((row, i) => el('tr', { 'data-lane': row.lane },
      [el('th', { scope: 'row' }, rowHead(row)), ...this.cells[i]])));
    if (!rows.length) {
      const empty = anyRun ? 'Every lane of this run is switched off.' : 'Start a run to see its metrics.';
      body.append(el('tr', {}, [el('td', { colspan: METRICS.length + 1, className: 'empty', text: empty })]));
    }
    this.root.replaceChildren(el('table', { className: 'metrics' }, [el('thead', {}, [head]), body]));
  }
}

/**
 * The charts in one sentence, for a screen reader (and under the charts for everyone): how far the run is and
 * how its lanes rank by the paper's tracking index, so the text says what the curves show. `run`: a RunData.
 */
export function summaryLine(run, hidden = new Set()) {
  if (!run) return 'No run yet: the charts are empty.';
  const rows = metricRows([run], hidden).filter((row) => typeof row.m.iae === 'number');
  const when = run.finished ? `Run ${run.status} at t = ${fmt(run.tReached, 3)} s` : `t = ${fmt(run.tReached, 3)} of ${fmt(run.duration, 3)} s`;
  if (!rows.length) return `${when}; no lane has data yet.`;
  rows.sort((a, b) => a.m.iae - b.m.iae);
  const ranked = rows.map((row) => `${laneTitle(row.lane)} ${fmt(row.m.iae)}` +
    (row.st.status === 'diverged' ? ` (diverged at ${fmt(row.st.diverged_at, 3)} s)` : ''));
  const lead = rows.length > 1 ? `; ${laneTitle(rows[0].lane)} tracks best` : '';
  return `${when}. Tracking error IAE (rad s), lowest first: ${ranked.join(', ')}${lead}.`;
}

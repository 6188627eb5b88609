// "Tune a lane": the lane's gains searched over their sliders' ranges for the lowest run metric, under limits the
// user writes (tv_u<40, phase_margin_deg>45, ...), by POST /api/tunes; the search drawn converging as it goes (the
// best so far after each batch), and "Apply to the sliders" puts the best gains into the scenario.

import { LANES, laneTitle, METRICS } from '../catalog.js';
import { el, listen, svg } from '../dom.js';
import { EVENTS } from '../events.js';
import { LANE_PARAMS } from '../fields.js';
import { diffOverrides } from '../scenario.js';

const POLL_MS = 400;
const DONE = new Set(['completed', 'failed', 'cancelled']);
// the gains a tune searches for each controller (the sliders' ranges; a range from 0 starts at its 1/400th)
const SEARCHED = { adrc: ['omega', 'kp', 'kd'], mfc: ['alpha_hat', 'kp', 'kd'], pd: ['kp', 'kd', 'ki'] };

const num = (x) => (x === null || x === undefined ? '–' : Number(x).toPrecision(4));

/** The searched fields of `lane` (its controller's) as POST /api/tunes's params: path -> [lo, hi]. */
export function searchSpace(lane, controller) {
  const fields = LANE_PARAMS[controller] ?? [];
  const params = {};
  for (const key of SEARCHED[controller] ?? []) {
    const f = fields.find((x) => x.key === key);
    if (f) params[`lanes.${lane}.${key}`] = [f.min > 0 ? f.min : f.max / 400, f.max];
  }
  return params;
}

/** The convergence: the best objective after each batch against the runs made, as a small SVG line. */
function convergence(history, budget) {
  const pts = history.filter((h) => h.objective !== null && h.objective > 0);
  const w = 240;
  const h = 60;
  if (pts.length < 1) return svg('svg', { width: w, height: h, role: 'img', 'aria-label': 'no batch yet' });
  const ys = pts.map((p) => Math.log10(p.objective));
  const lo = Math.min(...ys);
  const hi = Math.max(...ys);
  const x = (e) => (w * e) / Math.max(1, budget);
  const y = (v) => (hi > lo ? 4 + ((h - 8) * (hi - v)) / (hi - lo) : h / 2);
  const line = pts.map((p, i) => `${x(p.evaluations).toFixed(1)},${y(ys[i]).toFixed(1)}`).join(' ');
  return svg('svg', { width: w, height: h, className: 'tune-curve', role: 'img',
    'aria-label': `best so far: ${num(pts[pts.length - 1].objective)} after ${pts[pts.length - 1].evaluations} runs` },
  [svg('polyline', { points: line, fill: 'none', stroke: 'currentColor', 'stroke-width': 2 })]);
}

/** `root`: the page (#tune-*); `api`, `editor`. */
export function mount(root, store, { api, editor }) {
  const $ = (id) => root.querySelector(`#${id}`);
  let current = null; // the tune running: its id
  let best = null; // the last completed tune's best gains, applied by the button
  let timer = null;

  const status = (text, bad = false) => {
    $('tune-status').textContent = text;
    $('tune-status').classList.toggle('error', bad);
  };

  function lanes(_, s) {
    const on = LANES.filter((lane) => s.scenario?.lanes?.[lane]);
    const chosen = $('tune-lane').value;
    $('tune-lane').replaceChildren(...on.map((lane) => new Option(laneTitle(lane), lane)));
    if (on.includes(chosen)) $('tune-lane').value = chosen;
  }

  function draw(t) {
    const p = t.progress;
    const b = p.best;
    const bestText = b ? ` · best ${t.objective} ${num(b.objective)}${b.feasible ? '' : ' (breaks a limit)'}` : '';
    $('tune-progress').replaceChildren(
      el('p', { text: `${p.evaluations} of ${p.budget} runs${bestText}` }), convergence(t.history, p.budget));
  }

  function finished(t) {
    $('tune-cancel').hidden = true;
    $('tune-start').disabled = false;
    current = null;
    if (t.status !== 'completed') {
      status(`The tune ${t.status}${t.message ? `: ${t.message}` : ''}.`, t.status === 'failed');
      return;
    }
    const r = t.result;
    best = r.best;
    const rows = Object.entries(r.best).map(([path, v]) => el('tr', {}, [el('th', { scope: 'row', text: path }),
      el('td', { text: num(v) })]));
    $('tune-result').replaceChildren(el('table', { className: 'identify-table' }, [
      el('caption', { text: `Best of ${r.evaluations} runs: ${r.objective} ${num(r.metrics[r.objective])}` }),
      el('tbody', {}, rows)]));
    $('tune-apply').hidden = false;
    const edge = r.at_bound.length ? ` ${r.at_bound.join(', ')} ended at the end of its range: the best may lie beyond.`
      : '';
    status((r.feasible ? 'Tuned: the best meets every limit. Apply puts its gains on the sliders.'
      : 'No candidate met every limit: this is the one that broke them least. Apply puts its gains on the sliders.')
      + edge, !r.feasible);
  }

  async function poll() {
    if (!current) return;
    try {
      const t = await api.tuneGet(current);
      draw(t);
      if (DONE.has(t.status)) { finished(t); return; }
    } catch (err) {
      status(`The tune: ${err.detail ?? err.message}`, true);
    }
    timer = setTimeout(poll, POLL_MS);
  }

  async function start() {
    const s = store.state;
    const lane = $('tune-lane').value;
    if (!lane) { status('Switch a lane on to tune it.', true); return; }
    const constraints = $('tune-limits').value.split(',').map((x) => x.trim()).filter(Boolean);
    const budget = Number($('tune-budget').value);
    const body = { preset: s.presetName, overrides: diffOverrides(s.base, s.scenario), lane,
      params: searchSpace(lane, s.scenario.lanes[lane].controller ?? lane), objective: $('tune-objective').value,
      constraints, budget, seed: 0 };
    best = null;
    $('tune-apply').hidden = true;
    $('tune-result').replaceChildren();
    $('tune-start').disabled = true;
    status(`Tuning ${laneTitle(lane)}: ${budget} runs of this scenario, in batches…`);
    try {
      const t = await api.tune(body);
      current = t.id;
      $('tune-cancel').hidden = false;
      draw(t);
      poll();
    } catch (err) {
      $('tune-start').disabled = false;
      status(err.detail ?? err.message, true);
    }
  }

  async function cancel() {
    if (current) await api.tuneCancel(current).catch(() => {});
  }

  function apply() {
    if (!best) return;
    const refused = Object.entries(best).filter(([path, value]) => !editor.change(path, value, { applied: true }))
      .map(([p]) => p);
    status(refused.length ? `Applied, except ${refused.join(', ')} (locked by the lesson).`
      : `Applied: ${Object.entries(best).map(([p, v]) => `${p} = ${num(v)}`).join(', ')}.`);
  }

  $('tune-objective').replaceChildren(...METRICS.filter((m) => m.key !== 'sat_frac')
    .map((m) => new Option(`${m.label} (${m.unit})`, m.key)));
  const offs = [
    store.on([EVENTS.preset, EVENTS.scenario], lanes),
    listen($('tune-start'), 'click', start),
    listen($('tune-cancel'), 'click', cancel),
    listen($('tune-apply'), 'click', apply),
  ];
  if (store.state.scenario) lanes(null, store.state);
  return { destroy: () => { clearTimeout(timer); offs.forEach((off) => off()); } };
}

// A lane against a rig: the run form's choice (a lane of the scenario, a rig of GET /api/rigs) and, while the run on
// screen has a rig's lane, the Rig panel: the rig's address, its round trips (median, p99, max), deadline misses and
// losses, and one small chart of the residual y_rig − y_twin beside the controller's disturbance estimate d̂.
// The rig's extras come from GET /api/runs/{id}/rig, a page at a time, each second while the run goes.

import { laneTitle, rigTwin, RUN_FINISHED } from '../catalog.js';
import { el, listen, setText } from '../dom.js';
import { EVENTS } from '../events.js';
import { loadUPlot, theme, tickFmt, valueFmt } from '../plot.js';

export const POLL_MS = 1000;
const POINTS = 2000; // the most points of the panel's chart (the residual kept every `stride` samples)

const ms = (s) => (s === null || s === undefined ? '–' : `${(s * 1e3).toFixed(3)} ms`);

/** `doc`: the page (the run form's #rig-choice, the panel #rig); `api`: api.js's. */
export function mount(doc, store, { api }) {
  const $ = (id) => doc.getElementById(id);
  const [choice, on, laneSel, addrSel, panel] = ['rig-choice', 'rig-on', 'rig-lane', 'rig-address', 'rig'].map($);
  const [where, figures, chartBox] = ['rig-where', 'rig-figures', 'rig-chart'].map($);
  let shown = null; // { run, lane, twin, next, stride, t, residual, summary } of the run on screen
  let timer = null;
  let plot = null;
  let destroyed = false;

  // --------------------------------------------------------------------------------------- the run form

  function options(select, values, labels) {
    const keep = select.value;
    select.replaceChildren(...values.map((v, i) => el('option', { value: v, text: labels[i] })));
    if (values.includes(keep)) select.value = keep;
  }

  function form() {
    const { rigs, scenario } = store.state;
    const lanes = Object.keys(scenario?.lanes ?? {});
    choice.hidden = !rigs.length;
    if (!rigs.length) return;
    options(laneSel, lanes, lanes.map(laneTitle));
    options(addrSel, rigs.map((r) => r.address), rigs.map((r) => (r.busy ? `${r.address} (in use)` : r.address)));
    laneSel.disabled = addrSel.disabled = !on.checked;
    chosen();
  }

  function chosen() {
    const rig = on.checked && laneSel.value && addrSel.value ? { lane: laneSel.value, address: addrSel.value } : null;
    const same = JSON.stringify(rig) === JSON.stringify(store.state.rig);
    laneSel.disabled = addrSel.disabled = !on.checked;
    if (!same) store.update(EVENTS.rigs, { rig });
  }

  async function loadRigs() {
    // (GET /api/rigs is for who may start a run: not asked before /api/me says who the page is, nor while the
    // join screen waits for a student in class mode, where it answers 401)
    if (!mayRun()) return;
    try {
      const { items } = await api.rigs();
      if (!destroyed) store.update(EVENTS.rigs, { rigs: items });
    } catch {
      // (no rigs to offer: the choice stays hidden)
    }
    if (!destroyed) form();
  }

  // ------------------------------------------------------------------------------------------ the panel

  function figuresOf(summary) {
    const rtt = summary?.rtt_s ?? {};
    const rows = [
      ['round trip', `median ${ms(rtt.median)}, p99 ${ms(rtt.p99)}, max ${ms(rtt.max)}`],
      ['deadline misses', String(summary?.misses ?? 0)],
      ['periods', String(summary?.samples ?? 0)],
      ['lost samples', String(summary?.lost ?? 0)],
    ];
    figures.replaceChildren(...rows.flatMap(([k, v]) => [el('dt', { text: k }), el('dd', { text: v, 'data-key': k })]));
  }

  async function chart() {
    const uPlot = await loadUPlot();
    if (!uPlot || destroyed || !shown) return;
    const { rem, font, labelFont, grid, ticks } = theme();
    plot?.destroy();
    chartBox.replaceChildren();
    plot = new uPlot({
      width: Math.max(240, chartBox.clientWidth || 480), height: Math.round(rem * 12),
      scales: { x: { time: false }, res: {}, d: {} },
      axes: [
        { label: 't [s]', font, labelFont, grid, ticks, values: (u, v) => v.map(tickFmt) },
        { scale: 'res', label: 'residual [rad]', font, labelFont, grid, ticks, values: (u, v) => v.map(tickFmt) },
        { scale: 'd', side: 1, label: 'd̂ [rad/s²]', font, labelFont, grid: { show: false }, ticks,
          values: (u, v) => v.map(tickFmt) },
      ],
      series: [
        { label: 't [s]', value: valueFmt },
        { label: 'y_rig − y_twin', scale: 'res', stroke: '#222222', width: 1.5, value: valueFmt },
        { label: `${laneTitle(shown.lane)} d̂`, scale: 'd', stroke: '#1a6aa0', width: 1.25, dash: [5, 4], value: valueFmt },
      ],
    }, [[], [], []], chartBox);
    draw();
  }

  /** The d̂ of the rig's controller at each kept sample, from the run's samples (the nearest one drawn). */
  function dHat(t) {
    const run = shown.run;
    const times = run.t;
    const vals = run.data?.[shown.lane]?.d_hat ?? [];
    const out = new Array(t.length).fill(null);
    let j = 0;
    for (let i = 0; i < t.length; i++) {
      while (j + 1 < times.length && times[j + 1] <= t[i] + 1e-12) j++;
      if (times.length && Math.abs(times[j] - t[i]) <= 2 * run.ts * Math.max(1, shown.stride)) out[i] = vals[j] ?? null;
    }
    return out;
  }

  function draw() {
    if (!shown) return;
    figuresOf(shown.summary);
    if (plot) plot.setData([shown.t, shown.residual, dHat(shown.t)]);
  }

  async function poll() {
    timer = null;
    const mine = shown;
    if (!mine || destroyed) return;
    let more = false;
    try {
      const page = await api.rigRows(mine.run.id, mine.next);
      if (shown !== mine) return;
      setText(where, `Lane ${laneTitle(mine.twin)} against the rig at ${page.address} (its lane: ${laneTitle(mine.lane)}).`);
      for (let i = 0; i < page.t.length; i++) {
        if ((page.k0 + i) % mine.stride === 0) {
          mine.t.push(page.t[i]);
          mine.residual.push(page.residual[i]);
        }
      }
      mine.next = page.next;
      mine.summary = page.summary;
      more = page.next < page.n;
      draw();
    } catch {
      // (asked again at the next tick)
    }
    const going = !RUN_FINISHED.has(mine.run.status) || more;
    if (shown === mine && going) timer = setTimeout(poll, more ? 0 : POLL_MS);
  }

  function runChanged(_, s) {
    const run = s.run;
    const lane = run?.lanes?.find((l) => rigTwin(l)) ?? null;
    if (shown?.run === run && lane) return;
    clearTimeout(timer);
    timer = null;
    panel.hidden = !lane;
    if (!lane) {
      shown = null;
      plot?.destroy();
      plot = null;
      return;
    }
    const samples = Math.max(1, Math.round(run.duration / run.ts));
    shown = { run, lane, twin: rigTwin(lane), next: 0, stride: Math.max(1, Math.ceil(samples / POINTS)), t: [],
      residual: [], summary: null };
    setText(where, `Lane ${laneTitle(shown.twin)} against a rig (its lane: ${laneTitle(lane)}).`);
    figuresOf(null);
    chart();
    poll();
  }

  const mayRun = () => !!store.state.me && store.state.me.role !== 'anonymous';
  let signedIn = mayRun();
  const offs = [
    store.on(EVENTS.me, () => { // once signed in (the page re-reads /api/me: asked again only when that changes)
      if (mayRun() !== signedIn && (signedIn = mayRun())) loadRigs();
    }),
    listen(on, 'change', chosen),
    listen(laneSel, 'change', chosen),
    listen(addrSel, 'change', chosen),
    store.on([EVENTS.preset, EVENTS.scenario], form),
    store.on(EVENTS.run, runChanged),
    store.on(EVENTS.ended, () => { if (shown && !timer) poll(); loadRigs(); }), // (a rig it held is free now)
    store.on(EVENTS.phase, (_, s) => { if (s.phase === 'running') loadRigs(); }),
    store.on(EVENTS.frame, () => { if (shown) shown.dirty = true; }),
    store.on(EVENTS.paint, () => {
      // d̂ comes with the run's frames: redrawn a few times a second at most
      if (!shown?.dirty || !plot || Date.now() - (shown.drawn ?? 0) < 250) return;
      shown.dirty = false;
      shown.drawn = Date.now();
      draw();
    }),
  ];
  loadRigs();
  runChanged(null, store.state);
  return {
    /** What the panel shows now (for the tests' page API). */
    state: () => (shown ? { lane: shown.lane, next: shown.next, summary: shown.summary, points: shown.t.length } : null),
    destroy() {
      destroyed = true;
      clearTimeout(timer);
      plot?.destroy();
      offs.forEach((off) => off());
    },
  };
}

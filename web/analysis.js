// The Analysis panel: each lane's loop linearised about its rest point (POST /api/analysis), beside the signals.
// Three log-log plots drawn as SVG: the error the disturbance leaves (at the scenario's entry point), the voltage
// the measurement noise makes, and the loop gain at the plant input with its margins; vertical markers at the
// frequencies of the scenario's sine disturbances with a readout in words. Redrawn shortly after every change of
// the scenario; a run that saturates, or whose output goes where gravity's slope changes the plant the loop sees
// (the band each lane's answer gives), is said not to be described by the linear view.

import { EVENTS } from './events.js';
import { announcer } from './announce.js';
import { api } from './api.js';
import { laneColor, laneTextColor, laneTitle } from './catalog.js';
import { el, svg } from './dom.js';
import { analysisGuide } from './learn.js';

const POINTS = 160; // frequencies per request: smooth curves, a few ms of server time
const DELAY_MS = 15; // a dragged slider asks at most once per this; one request is in flight at a time: a newer one
// aborts it (AbortController), and the newest wins
const SAT_LIMIT = 0.01; // saturated in more than this fraction of its samples: not linear (the answer's own wins)
// the saturation is judged once a live run has covered this much of its time (or ended): over its first instants a
// start's transient saturates most samples, which says nothing of the loop. Once said of a live run, the notice
// stays until the run ends (its share so far crosses the limit back and forth; each time the notice came or went,
// it moved the controllers' card below it), then the run's final figures decide.
const SAT_JUDGED_AFTER_S = 1;
const W = 320;
const H = 170;
const PAD = { l: 44, r: 8, t: 18, b: 26 };

const INPUT_WORDS = {
  output_disturbance: 'the output disturbance',
  input_disturbance: 'the input-voltage disturbance',
  load_torque: 'the load torque',
  reference: 'the reference',
};

const fmt = (v, d = 3) => (v === null || v === undefined || !Number.isFinite(v) ? '–' : Number(v).toPrecision(d));

/** n log-spaced frequencies from 0.1 rad/s to 0.9 of the Nyquist frequency. */
/** The lanes of ``run`` the linear view describes: the scenario's own (a run against a rig also has the rig's
 * lane, ``<lane>_rig``, which no model of the scenario's is). */
export function describedLanes(run, scenario) {
  const own = scenario?.lanes;
  return (run?.lanes ?? []).filter((lane) => !own || Object.hasOwn(own, lane));
}

export function frequencies(ts, n = POINTS) {
  const a = Math.log10(0.1);
  const b = Math.log10((0.9 * Math.PI) / ts);
  return Array.from({ length: n }, (_, i) => 10 ** (a + ((b - a) * i) / (n - 1)));
}

/** Where the scenario's first disturbance term enters, as an analysis input. */
export function disturbanceInput(sc) {
  const d = sc?.disturbance;
  const where = d && d.enabled !== false && d.kind !== 'none' ? d.where
    : (d?.extra ?? []).find((t) => t.kind !== 'none')?.where;
  return { output: 'output_disturbance', input: 'input_disturbance', load: 'load_torque' }[where] ?? 'output_disturbance';
}

/** The value of a sampled curve at frequency f, interpolated in log-log. */
export function interpolate(omega, values, f) {
  if (!values.length || f <= omega[0]) return values[0] ?? null;
  for (let i = 1; i < omega.length; i += 1) {
    if (omega[i] >= f) {
      const t = (Math.log(f) - Math.log(omega[i - 1])) / (Math.log(omega[i]) - Math.log(omega[i - 1]));
      const a = values[i - 1];
      const b = values[i];
      if (a === null || b === null || a <= 0 || b <= 0) return a ?? b;
      return Math.exp(Math.log(a) + t * (Math.log(b) - Math.log(a)));
    }
  }
  return values[values.length - 1];
}

export class AnalysisPanel {
  /** `root`: the panel's card; `onDrawn(data)`: an answer was drawn. */
  constructor(root, { onDrawn = () => {} } = {}) {
    this.root = root;
    this.onDrawn = onDrawn;
    this.timer = null;
    this.inFlight = null; // the AbortController of the request on its way
    this.seq = 0; // requests sent
    this.answered = 0; // the request whose answer is shown
    this.data = null;
    this.scenario = null;
    this.satFrac = {};
    this.drawn = 0; // how many times the plots were drawn (the browser tests wait on it)
    this.notice = el('p', { className: 'analysis-notice', role: 'status', hidden: true });
    this.readout = el('p', { className: 'analysis-readout' });
    const said = el('p', { className: 'sr analysis-said', role: 'status' });
    this.plots = el('div', { className: 'analysis-plots' });
    this.marginsBox = el('p', { className: 'analysis-margins' });
    this.errorBox = el('p', { className: 'error', role: 'alert', hidden: true });
    root.replaceChildren(
      el('div', { className: 'card-head' }, [el('h2', { id: 'analysis-h' }, ['Analysis ',
        el('span', { className: 'sub', text: 'the linearised loops' })])]),
      el('p', { className: 'help', text: 'Each lane\'s loop linearised about its rest point and sampled as the '
        + 'controller runs it: how much of a sine disturbance stays in the error, how much voltage the sensor noise '
        + 'makes, and the loop gain with its margins. Dashed purple lines: the frequencies of the scenario\'s '
        + 'disturbance.' }),
      this.notice, this.readout, said, this.plots, this.marginsBox,
      el('details', { className: 'analysis-learn' }, [el('summary', { text: 'How to read these plots' }), ...analysisGuide()]),
      this.errorBox);
    this.said = announcer(said); // the readout, spoken on change, every few seconds
  }

  /** Nothing left waiting: no timer, no request on its way, no answer drawn after this. */
  destroy() {
    clearTimeout(this.timer);
    this.timer = null;
    this.seq += 1; // (an answer still on its way is dropped)
    this.inFlight?.abort();
    this.inFlight = null;
    this.said.destroy();
  }

  /** The scenario changed: ask again after a short pause (the last change wins). */
  update(scenario) {
    if (!scenario?.lanes || !Object.keys(scenario.lanes).length) return;
    this.scenario = scenario;
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.fetch(), DELAY_MS);
  }

  /** The run on screen: its voltage saturation per lane (metrics.sat_frac) and how far its true output q went
   * (scanned as the samples arrive) say whether the linear view describes it. */
  setRun(run) {
    const judged = run && (run.finished || run.tReached >= Math.min(SAT_JUDGED_AFTER_S, run.duration || Infinity));
    const on = run && !run.finished ? run.id : null;
    // the live run has ended (or another is shown): its final figures decide, even if they are the last ones seen
    const ended = Boolean(this.runOn) && on !== this.runOn;
    this.runOn = on;
    const described = new Set(describedLanes(run, this.scenario));
    const sat = judged ? Object.fromEntries(Object.entries(run?.metrics ?? {}).filter(([lane]) => described.has(lane))
      .map(([lane, m]) => [lane, m?.sat_frac ?? 0])) : {};
    const moved = this.scan(run);
    if (!moved && !ended && JSON.stringify(sat) === JSON.stringify(this.satFrac)) return;
    this.satFrac = sat;
    this.showNotice();
  }

  /** Extend each lane's lowest and highest q by the samples not yet seen; true when an extreme moved. */
  scan(run) {
    if (!run?.data) return false;
    if (this.scanned?.id !== run.id || this.scanned.length > run.length) {
      this.scanned = { id: run.id, length: 0 };
      this.extent = {};
    }
    let moved = false;
    for (const lane of describedLanes(run, this.scenario)) {
      const q = run.data[lane]?.q ?? [];
      const ext = this.extent[lane] ?? { min: Infinity, max: -Infinity };
      for (let i = this.scanned.length; i < q.length; i += 1) {
        const v = q[i];
        if (v === null || !Number.isFinite(v)) continue;
        if (v < ext.min) { ext.min = v; moved = true; }
        if (v > ext.max) { ext.max = v; moved = true; }
      }
      this.extent[lane] = ext;
    }
    this.scanned.length = run.length;
    return moved;
  }

  /** Why the linear view does not describe a lane's run, in words ('' when it does). */
  reasons(lane) {
    const band = this.data?.lanes?.[lane]?.linear_range;
    const limit = band?.sat_frac_limit ?? SAT_LIMIT;
    const out = [];
    const f = this.satFrac[lane] ?? 0;
    if (f > limit) out.push(`saturated ${(100 * f).toFixed(0)}% of the time: the voltage hit its limit, which the `
      + 'linearised loop leaves out');
    const ext = this.extent?.[lane];
    if (band && ext && ext.min <= ext.max) {
      const low = band.q_low_rad;
      const high = band.q_high_rad;
      const far = low !== null && ext.min < low ? ext.min : (high !== null && ext.max > high ? ext.max : null);
      if (far !== null) {
        out.push(`far from the rest point: the output went to ${fmt(far)} rad, outside ${fmt(low)} .. ${fmt(high)} rad, `
          + `where gravity's slope changes the plant at the loop's crossover (${fmt(band.crossover_rad_s)} rad/s) by `
          + `more than ${(100 * band.plant_change_limit).toFixed(0)}%`);
      }
    }
    return out.join('; ');
  }

  async fetch() {
    const sc = this.scenario;
    const seq = ++this.seq;
    this.inFlight?.abort(); // (overtaken: its answer would be dropped, so it is not waited for)
    const controller = new AbortController();
    this.inFlight = controller;
    const dist = disturbanceInput(sc);
    const body = {
      scenario: sc,
      omega: frequencies(sc.ts ?? 0.001),
      inputs: [...new Set([dist, 'noise'])],
      outputs: ['e', 'u'],
    };
    try {
      const data = await api.analysis(body, controller.signal);
      if (seq !== this.seq) return; // a newer request is on its way
      this.data = data;
      this.answered = seq;
      this.errorBox.hidden = true;
      this.draw();
    } catch (err) {
      if (seq !== this.seq || err?.name === 'AbortError') return;
      this.errorBox.textContent = `No analysis for this setup: ${err.message}`;
      this.errorBox.hidden = false;
    } finally {
      if (this.inFlight === controller) this.inFlight = null;
    }
  }

  showNotice() {
    const lanes = Object.keys({ ...this.satFrac, ...(this.extent ?? {}) })
      .map((lane) => [lane, this.reasons(lane)]).filter(([, why]) => why);
    if (!lanes.length && this.noticeFor && this.noticeFor === this.runOn) return; // (said of this live run: it stays)
    this.noticeFor = lanes.length ? this.runOn : null;
    if (!lanes.length) {
      this.notice.hidden = true;
      this.notice.textContent = '';
      this.notice.dataset.lanes = '';
      return;
    }
    const which = lanes.map(([lane, why]) => `${laneTitle(lane)} (${why})`).join(', ');
    const all = lanes.map(([, why]) => why).join(' ');
    const would = [all.includes('saturated') ? 'without the voltage limit' : '',
      all.includes('far from') ? 'near its rest point' : ''].filter(Boolean).join(' and ');
    this.notice.textContent = `The linear view does not describe this run for ${which}. Read these plots as what `
      + `the loop would do ${would}.`;
    this.notice.dataset.lanes = lanes.map(([lane]) => lane).join(' ');
    this.notice.hidden = false;
  }

  draw() {
    const d = this.data;
    const lanes = Object.entries(d.lanes);
    const dist = d.disturbance_input ?? disturbanceInput(d.scenario);
    const markers = d.markers.map((m) => m.frequency_rad_s);
    const curves = (pick) => lanes.map(([lane, l]) => ({ lane, color: laneColor(lane, l.controller), values: pick(l) }));
    this.plots.replaceChildren(
      this.plot('e-dist', `|e| per unit of ${INPUT_WORDS[dist] ?? dist}`, d.omega,
        curves((l) => l.responses[dist]?.e?.magnitude ?? []), markers),
      this.plot('u-noise', '|u| per rad of sensor noise [V/rad]', d.omega,
        curves((l) => l.responses.noise?.u?.magnitude ?? []), markers),
      this.plot('loop-gain', '|L|, the loop gain at the plant input', d.omega,
        curves((l) => l.loop_gain.magnitude), markers, 1),
    );
    this.marginsBox.replaceChildren(...lanes.map(([lane, l]) => {
      const m = l.margins;
      return el('span', { className: 'lane-margins', 'data-lane': lane, style: `color: ${laneTextColor(lane, l.controller)}`,
        text: `${laneTitle(lane)}: ${l.stable ? 'stable' : 'UNSTABLE'}, phase margin ${fmt(m.phase_margin_deg)}° `
        + `at ${fmt(m.gain_crossover_rad_s)} rad/s, gain margin ${fmt(m.gain_margin_db)} dB`
        + (l.open_loop_unstable ? ` (${l.open_loop_unstable} unstable open-loop poles: read the poles, not the margins)` : '') });
    }));
    this.readout.textContent = d.markers.map((m) => {
      const parts = lanes.map(([lane, l]) => {
        const resp = l.responses[m.input]?.e?.magnitude ?? l.responses[dist]?.e?.magnitude ?? [];
        return `${laneTitle(lane)} ${fmt(interpolate(d.omega, resp, m.frequency_rad_s), 2)}`;
      });
      return `At ${fmt(m.frequency_rad_s)} rad/s: ${parts.join(', ')} of ${INPUT_WORDS[m.input] ?? m.input} stays in e.`;
    }).join(' ') || 'This scenario has no sine disturbance to mark.';
    this.said.say(this.readout.textContent);
    this.showNotice();
    this.drawn += 1;
    this.root.dataset.drawn = String(this.drawn);
    this.onDrawn(d);
  }

  /** One log-log plot: a path per lane, markers at the disturbance frequencies, an optional unit line. */
  plot(id, label, omega, curves, markers, unit = null) {
    const box = svg('svg', { viewBox: `0 0 ${W} ${H}`, class: 'analysis-plot', 'data-plot': id, role: 'img',
      'aria-label': label });
    const all = curves.flatMap((c) => c.values).filter((v) => v !== null && v > 0);
    let lo = Math.floor(Math.log10(Math.min(...all, unit ?? Infinity)));
    let hi = Math.ceil(Math.log10(Math.max(...all, unit ?? 0)));
    if (!Number.isFinite(lo) || !Number.isFinite(hi)) { lo = -1; hi = 1; }
    if (hi - lo > 8) lo = hi - 8;
    if (hi === lo) hi = lo + 1;
    const x0 = Math.log10(omega[0]);
    const x1 = Math.log10(omega[omega.length - 1]);
    const X = (w) => PAD.l + ((Math.log10(w) - x0) / (x1 - x0)) * (W - PAD.l - PAD.r);
    const Y = (v) => PAD.t + ((hi - Math.log10(Math.max(v, 10 ** (lo - 1)))) / (hi - lo)) * (H - PAD.t - PAD.b);
    box.append(svg('text', { x: PAD.l, y: 12, class: 'plot-title' }, label));
    for (let e = lo; e <= hi; e += 1) {
      box.append(svg('line', { x1: PAD.l, x2: W - PAD.r, y1: Y(10 ** e), y2: Y(10 ** e), class: 'grid' }));
      box.append(svg('text', { x: PAD.l - 4, y: Y(10 ** e) + 3, class: 'tick', 'text-anchor': 'end' }, `1e${e}`));
    }
    for (let e = Math.ceil(x0); e <= Math.floor(x1); e += 1) {
      box.append(svg('line', { x1: X(10 ** e), x2: X(10 ** e), y1: PAD.t, y2: H - PAD.b, class: 'grid' }));
      box.append(svg('text', { x: X(10 ** e), y: H - PAD.b + 12, class: 'tick', 'text-anchor': 'middle' }, `${10 ** e}`));
    }
    box.append(svg('text', { x: W - PAD.r, y: H - 2, class: 'tick', 'text-anchor': 'end' }, 'ω [rad/s]'));
    if (unit !== null) box.append(svg('line', { x1: PAD.l, x2: W - PAD.r, y1: Y(unit), y2: Y(unit), class: 'unit' }));
    for (const f of markers) {
      if (f < omega[0] || f > omega[omega.length - 1]) continue;
      box.append(svg('line', { x1: X(f), x2: X(f), y1: PAD.t, y2: H - PAD.b, class: 'marker', 'data-frequency': f }));
    }
    for (const c of curves) {
      const pts = c.values.map((v, i) => (v === null || !(v > 0) ? null : `${X(omega[i]).toFixed(1)},${Y(v).toFixed(1)}`));
      const d = pts.reduce((acc, p, i) => (p === null ? acc : `${acc}${acc && pts[i - 1] !== null ? 'L' : 'M'}${p}`), '');
      if (d) box.append(svg('path', { d, class: 'curve', stroke: c.color, 'data-lane': c.lane }));
    }
    return box;
  }
}

/**
 * The Analysis panel as a view: `root` its card. Asks again on every change of the scenario, judges the run on
 * screen at each paint, and keeps the answer drawn in the store (`analysis`). `destroy()` leaves nothing behind.
 */
export function mount(root, store) {
  const panel = new AnalysisPanel(root, { onDrawn: (data) => store.update(EVENTS.analysis, { analysis: data }) });
  const offs = [
    store.on([EVENTS.preset, EVENTS.scenario, EVENTS.pace], (_, s) => panel.update(s.scenario)), // every change of the scenario
    store.on(EVENTS.paint, (_, s) => { if (s.run) panel.setRun(s.run); }),
  ];
  if (store.state.scenario) panel.update(store.state.scenario);
  return {
    panel,
    destroy() {
      offs.forEach((off) => off());
      panel.destroy();
      root.replaceChildren();
    },
  };
}

// The projector's view (#/spotlight/ID): the run the teacher put in the spotlight of a class, full-size and followed
// live on its own stream (the run's WS with a one-time ticket), drawn as three large SVG charts over the last
// WINDOW_S simulated seconds: the output and its reference, the error e, the control u, one line per lane. The
// owner's name is shown unless the spotlight hides names. Which run it is comes from console.js's ClassFeed.

import { EVENTS } from './events.js';
import { api as defaultApi, token } from './api.js';
import { LANE_TITLES, laneColor } from './catalog.js';
import { ClassFeed, sparkPoints, watchUrl } from './console.js';
import { el, setText, svg } from './dom.js';
import { RunData } from './frames.js';
import { RunStream, streamUrl } from './socket.js';

export const WINDOW_S = 20;
const SIGNALS = ['q_ref', 'y', 'e', 'u'];
const PANELS = [
  { title: 'output y (solid) and reference q_ref (dotted grey) [rad]', signals: ['y', 'q_ref'] },
  { title: 'error e = q_ref − y [rad]', signals: ['e'] },
  { title: 'control u [V]', signals: ['u'] },
];
const W = 1000;
const H = 180;

/** The samples of `run` to draw: the indices of the last `windowS` simulated seconds. */
export function windowOf(t, windowS = WINDOW_S) {
  const n = t.length;
  if (!n) return [0, 0];
  const from = t[n - 1] - windowS;
  let i = n - 1;
  while (i > 0 && t[i - 1] >= from) i -= 1;
  return [i, n];
}

/**
 * `root`: the #spotlight section; `cover`: the page's parts it takes the place of. Returns `show(classId)` (the
 * class's spotlight followed; null: the first class) and `hide()`.
 */
export function mount(root, store, { api = defaultApi, cover = [] } = {}) {
  let shown = false;
  let feed = null;
  let stream = null;
  let data = null;
  let runId = null;
  let timer = null;
  const title = el('h2', { id: 'spotlight-h', text: 'Spotlight' });
  const who = el('p', { className: 'spotlight-who', id: 'spotlight-who' });
  const line = el('p', { className: 'spotlight-line', id: 'spotlight-line', role: 'status', 'aria-live': 'polite' });
  const charts = el('div', { className: 'spotlight-charts', id: 'spotlight-charts' });
  const legend = el('p', { className: 'spotlight-legend' });

  async function show(classId) {
    shown = true;
    for (const part of cover) if (part) part.hidden = true;
    root.hidden = false;
    const me = store.state.me;
    if (me?.role !== 'teacher') {
      stop();
      root.replaceChildren(title, el('p', { className: 'console-refused',
        text: 'The projector view is the teacher\'s: it shows the run the teacher spotlights in the class console.' }));
      return;
    }
    root.replaceChildren(title, who, line, legend, charts);
    let id = classId;
    if (!id) {
      try { id = (await api.classes())[0]?.id ?? null; } catch (err) { store.emit(EVENTS.problem, { error: err }); return; }
    }
    if (!shown) return;
    if (!id) { setText(line, 'No class yet: make one in the class console.'); return; }
    feed?.close();
    feed = new ClassFeed({
      url: async () => watchUrl(document.baseURI, id, (await api.streamTicket()).ticket),
      socket: (href) => new WebSocket(href),
      getClass: () => api.classRoster(id),
      onClass: (c) => follow(c.spotlight),
      onError: () => {},
    });
    feed.start();
    timer = setInterval(draw, 250);
  }

  function follow(spot) {
    const hidden = spot?.hide_names ?? false;
    setText(who, !spot ? '' : hidden ? 'A student\'s run' : `${spot.owner_name ?? 'The teacher'}'s run`);
    root.dataset.hideNames = hidden ? '1' : '0';
    if ((spot?.run_id ?? null) === runId) return;
    stream?.close();
    stream = null;
    data = null;
    runId = spot?.run_id ?? null;
    root.dataset.run = runId ?? '';
    if (!runId) { setText(line, 'Nothing in the spotlight: choose a student\'s run in the class console.'); draw(); return; }
    const id = runId;
    api.run(id).then((run) => {
      if (runId !== id) return;
      const ts = run.scenario?.ts ?? 0.001;
      data = new RunData({ id, lanes: Object.keys(run.lanes ?? run.scenario?.lanes ?? {}), signals: SIGNALS,
        status: run.status, duration: run.duration, ts });
      data.preset = run.preset ?? run.scenario?.name ?? null;
      const every = Math.max(1, Math.round(0.01 / ts)); // 100 samples per simulated second: smooth at any size
      stream = new RunStream(async () => streamUrl(document.baseURI, id, { history: 'true', every,
        signals: SIGNALS.join(','), ticket: token() ? (await api.streamTicket()).ticket : null }), {
        onFrame: (frame) => { if (data?.id === id) data.apply(frame); },
      });
      stream.open();
    }, (err) => setText(line, `The spotlighted run cannot be read: ${err.message}`));
  }

  function draw() {
    if (!shown || !data) { if (!data) charts.replaceChildren(); return; }
    const status = data.status;
    setText(line, `${status} t = ${data.tReached.toFixed(1)} / ${data.duration} s`);
    legend.replaceChildren(...data.lanes.map((lane) => el('span', { className: 'spotlight-lane' }, [
      el('span', { className: 'swatch', style: `background:${laneColor(lane)}` }), ` ${LANE_TITLES[lane] ?? lane} `])));
    const [i0, i1] = windowOf(data.t);
    const t = data.t.slice(i0, i1);
    const t1 = t.length ? t[t.length - 1] : 0;
    const t0 = Math.max(0, t1 - WINDOW_S);
    charts.replaceChildren(...PANELS.map((panel) => {
      let lo = Infinity;
      let hi = -Infinity;
      for (const lane of data.lanes) for (const s of panel.signals) {
        for (const v of data.data[lane][s].slice(i0, i1)) if (Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
      }
      if (!Number.isFinite(lo)) { lo = -1; hi = 1; }
      const pad = (hi - lo) * 0.05 || 0.5;
      const lines = [];
      const line = (lane, s, stroke, dash = null) => svg('polyline', { points: sparkPoints(t, data.data[lane][s].slice(i0, i1),
        { width: W, height: H, t0, t1: Math.max(t1, t0 + WINDOW_S), lo: lo - pad, hi: hi + pad }), fill: 'none', stroke,
      'stroke-width': '2.5', 'stroke-dasharray': dash, 'data-lane': lane, 'data-signal': s });
      for (const lane of data.lanes) {
        for (const s of panel.signals) if (s !== 'q_ref') lines.push(line(lane, s, laneColor(lane)));
      }
      // the reference is every lane's: drawn once, dotted grey, over the outputs
      if (panel.signals.includes('q_ref') && data.lanes.length) lines.push(line(data.lanes[0], 'q_ref', '#5f6b7a', '3 7'));
      const zero = lo - pad < 0 && hi + pad > 0 ? H - ((0 - (lo - pad)) / (hi - lo + 2 * pad)) * H : null;
      return el('figure', { className: 'spotlight-panel' }, [
        el('figcaption', { text: `${panel.title}: from ${(lo).toPrecision(3)} to ${(hi).toPrecision(3)}` }),
        (() => {
          const g = svg('svg', { viewBox: `0 0 ${W} ${H}`, preserveAspectRatio: 'none', role: 'img',
            'aria-label': panel.title });
          if (zero !== null) g.append(svg('line', { x1: 0, x2: W, y1: zero, y2: zero, stroke: '#c8ccd2', 'stroke-width': '1' }));
          g.append(...lines);
          return g;
        })(),
      ]);
    }));
  }

  function stop() {
    feed?.close();
    feed = null;
    stream?.close();
    stream = null;
    data = null;
    runId = null;
    clearInterval(timer);
    timer = null;
  }

  function hide() {
    if (!shown) return;
    shown = false;
    stop();
    root.hidden = true;
    const joining = !document.getElementById('join')?.hidden; // (the join screen keeps them hidden)
    if (!joining) for (const part of cover) if (part) part.hidden = false;
  }

  return { show, hide, get data() { return data; } };
}

// The results: one metric per configuration for every lane side by side, on one shared colour scale: a heat map
// for two axes (one tab stop, the arrow keys move between its cells, Enter or Space or a click opens a cell in the
// live view), a line for one, words for a lane no axis touches; the metric chosen above them.

import { laneColor, laneTitle, METRICS } from '../../catalog.js';
import { el, listen, svg } from '../../dom.js';
import { SWEEP_EVENTS } from '../../events.js';
import { distr, loadUPlot, PlotSet } from '../../plot.js';
import { cellWords, colour, inkOn, label, num, rgbAt, rove, scale, step, VIRIDIS } from '../heat.js';
import { liveLink, touches } from '../spec.js';

const W = 460;
const H = 320;
const M = { l: 64, r: 8, t: 8, b: 46 };

/**
 * `root`: the results card (#metric, #plots); `session`: the SweepSession (the metric chosen goes to it);
 * `open(url)`: go to the live view of a configuration; `onDrawn(n)`: the plots of a grid are in the page (the
 * n-th time).
 */
export function mount(root, store, { session, open, onDrawn = () => {} }) {
  const $ = (id) => root.querySelector(`#${id}`);
  const box = $('plots');
  const metric = $('metric');
  const plots = new PlotSet(); // the line plots on screen, destroyed before the next are drawn
  const maps = new WeakMap(); // a heat map's svg -> its cells, by axis 0 then axis 1
  const frames = new Set(); // animation frames asked for, not yet run
  let drawn = 0;
  let shown = 0; // which grid is being drawn: a newer one wins over a line plot still waiting for uPlot

  const openConfig = (values) => open(liveLink(store.state.sweep, values));

  /** Put `parts` where the plots go, the line plots there before destroyed (uPlot keeps listeners until then). */
  function showPlots(...parts) {
    plots.destroy();
    box.replaceChildren(...parts);
  }

  function heatMap(lane, data, grid, sc) {
    const [ax0, ax1] = grid.axes;
    const [n0, n1] = grid.shape;
    const cw = (W - M.l - M.r) / n0;
    const ch = (H - M.t - M.b) / n1;
    const map = svg('svg', { viewBox: `0 0 ${W} ${H}`, class: 'heat', 'data-lane': lane, role: 'group',
      'aria-label': `${lane}: ${grid.metric} over ${ax0.path} and ${ax1.path}; the arrow keys move between the cells` });
    // tick labels thinned to those that fit side by side (about 7 px a character at the page's font size)
    const widest = Math.max(...ax0.values.map((v) => label(v).length));
    const every0 = Math.max(1, Math.ceil((7 * widest + 8) / cw));
    const every1 = Math.max(1, Math.ceil(15 / ch));
    const cells = [];
    for (let i = 0; i < n0; i += 1) {
      cells.push([]);
      for (let j = 0; j < n1; j += 1) {
        const v = data.z[i][j];
        const x = M.l + i * cw;
        const y = H - M.b - (j + 1) * ch;
        const said = cellWords(grid, data, i, j);
        // a button for the keyboard too: the map is one tab stop; the ink (black or white) of its number and of
        // its focus outline stands out on its fill
        const ink = v === null ? '#000' : inkOn(rgbAt(sc.at(v)));
        const rect = svg('rect', { x, y, width: cw, height: ch,
          class: `${v === null ? 'cell failed' : 'cell'} ${ink === '#000' ? 'on-light' : 'on-dark'}`,
          'data-i': i, 'data-j': j, tabindex: i === 0 && j === 0 ? 0 : -1, role: 'button',
          'aria-label': `${said}: open in the live view` });
        if (v !== null) rect.setAttribute('fill', colour(sc.at(v)));
        rect.append(svg('title', {}, `${said} — click to open in the live view`));
        cells[i].push(rect);
        map.append(rect);
        if (v !== null && cw >= 6.2 * num(v).length + 4 && ch >= 13) { // the number, where it fits in its cell
          map.append(svg('text', { x: x + cw / 2, y: y + ch / 2 + 3, 'text-anchor': 'middle', class: 'value',
            fill: ink, style: `fill: ${ink}` }, num(v)));
        }
      }
    }
    maps.set(map, { cells, grid, n0, n1 });
    ax0.values.forEach((v, i) => {
      if (i % every0) return;
      map.append(svg('text', { x: M.l + (i + 0.5) * cw, y: H - M.b + 14, 'text-anchor': 'middle' }, label(v)));
    });
    ax1.values.forEach((v, j) => {
      if (j % every1) return;
      map.append(svg('text', { x: M.l - 6, y: H - M.b - (j + 0.5) * ch + 4, 'text-anchor': 'end' }, label(v)));
    });
    map.append(svg('text', { x: M.l + (W - M.l - M.r) / 2, y: H - 8, 'text-anchor': 'middle' }, ax0.path));
    map.append(svg('text', { x: 12, y: M.t + (H - M.t - M.b) / 2, 'text-anchor': 'middle',
      transform: `rotate(-90 12 ${M.t + (H - M.t - M.b) / 2})` }, ax1.path));
    return map;
  }

  /** The heat map cell an event is about, with its map: { rect, i, j, map } or null. */
  function cellOf(event) {
    const rect = event.target instanceof Element ? event.target.closest('svg.heat rect.cell') : null;
    const map = rect && maps.get(rect.ownerSVGElement);
    return map ? { rect, i: Number(rect.dataset.i), j: Number(rect.dataset.j), map } : null;
  }

  function openCell({ i, j, map }) {
    const [ax0, ax1] = map.grid.axes;
    openConfig([ax0.values[i], ax1.values[j]]);
  }

  function onKey(event) {
    const cell = cellOf(event);
    if (!cell) return;
    if (event.key === 'Enter' || event.key === ' ') { event.preventDefault(); openCell(cell); return; }
    const to = step(event.key, cell.i, cell.j, cell.map.n0, cell.map.n1);
    if (!to) return;
    event.preventDefault();
    rove(cell.map.cells, cell.map.cells[to[0]][to[1]]);
  }

  /** A lane no axis changes, said in words rather than drawn as a flat map or line. */
  function unchanged(lane, data, grid) {
    const values = data.z.flat().filter((v) => v !== null);
    const same = values.length && values.every((v) => v === values[0]);
    return el('p', { className: 'unchanged', text: `Unchanged: no axis of this sweep touches ${laneTitle(lane)}`
      + (same ? `; ${grid.metric} = ${num(values[0])} in every configuration.` : '.') });
  }

  function figure(lane, data, body) {
    const title = `${laneTitle(lane)}${data.controller !== lane ? ` (${data.controller})` : ''}`;
    const grey = [data.failed ? `${data.failed} failed` : '', data.cancelled ? `${data.cancelled} not run (cancelled)` : '']
      .filter(Boolean).join(', ');
    const failed = grey ? ` · ${grey} (grey)` : '';
    return el('figure', { className: 'plot', 'data-lane': lane, style: `--lane: ${laneColor(lane, data.controller)}` }, [
      el('figcaption', {}, [el('span', { className: 'swatch' }), el('span', { text: `${title}${failed}` })]),
      body,
    ]);
  }

  function ramp(sc, grid) {
    const unit = METRICS.find((c) => c.key === grid.metric)?.unit ?? grid.unit;
    const stops = VIRIDIS.map((c, k) => `${c} ${(100 * k) / (VIRIDIS.length - 1)}%`).join(', ');
    return el('div', { className: 'scale' }, [
      el('span', { text: sc.empty ? '–' : num(sc.lo) }),
      el('span', { className: 'ramp', style: `background: linear-gradient(to right, ${stops})` }),
      el('span', { text: sc.empty ? '–' : num(sc.hi) }),
      el('span', { text: `${grid.metric} [${unit}]${sc.log ? ', log scale' : ''}${grid.samples > 1 ? `, mean of ${grid.samples} samples` : ''}` }),
    ]);
  }

  async function linePlots(grid) {
    const uPlot = await loadUPlot();
    if (!uPlot) return [el('div', { className: 'missing', text: 'The line plot needs uPlot: run npm install in web/, then reload.' })];
    const axis = grid.axes[0];
    const numeric = axis.values.every((v) => typeof v === 'number');
    const xs = numeric ? axis.values : axis.values.map((_, i) => i);
    const figures = [];
    for (const [lane, data] of Object.entries(grid.lanes)) {
      if (!touches(grid, store.state.sweep, lane)) {
        figures.push(figure(lane, data, unchanged(lane, data, grid)));
        continue;
      }
      const plotBox = el('div', { className: 'line-plot' });
      const stroke = laneColor(lane, data.controller);
      const series = [{ label: axis.path }, { label: grid.metric, stroke, width: 2, points: { show: true, size: 6 } }];
      const rows = [xs, data.z];
      if (grid.samples > 1) {
        series.push({ label: 'min', stroke, dash: [4, 4], width: 1 }, { label: 'max', stroke, dash: [4, 4], width: 1 });
        rows.push(data.low, data.high);
      }
      figures.push(figure(lane, data, plotBox));
      const frame = requestAnimationFrame(() => {
        frames.delete(frame);
        if (!plotBox.isConnected) return; // replaced before it was drawn
        const plot = plots.add(new uPlot({
          width: Math.max(300, plotBox.clientWidth || 420), height: 280, series,
          scales: { x: { time: false, distr: distr(numeric && axis.kind === 'log') } },
          axes: [{ label: axis.path, values: numeric ? undefined : (_, ticks) => ticks.map((t) => label(axis.values[t] ?? '')) }, { label: grid.metric }],
        }, rows, plotBox));
        // (on the plot's own element: gone with it when the plot is destroyed)
        plot.over.addEventListener('click', () => {
          const i = plot.cursor.idx;
          if (i !== null && i !== undefined) openConfig([axis.values[i]]);
        });
        plotBox.dataset.points = String(xs.length);
      });
      frames.add(frame);
    }
    return figures;
  }

  async function draw(_, s) {
    const { grid } = s;
    const mine = ++shown;
    const sc = scale(grid);
    let parts;
    if (grid.axes.length === 2) {
      parts = Object.entries(grid.lanes).map(([lane, data]) => figure(lane, data,
        touches(grid, s.sweep, lane) ? heatMap(lane, data, grid, sc) : unchanged(lane, data, grid)));
      parts.push(ramp(sc, grid));
    } else if (grid.axes.length === 1) {
      parts = await linePlots(grid);
      if (mine !== shown) return; // a newer grid came while uPlot loaded
    } else {
      parts = [el('p', { className: 'empty', text: `This sweep has ${grid.axes.length} axes: a heat map shows two, a line one. `
        + 'Download the table to look at it another way.' })];
    }
    showPlots(...parts);
    drawn += 1;
    onDrawn(drawn);
  }

  metric.replaceChildren(...METRICS.map((c) => new Option(`${c.label} [${c.unit}]`, c.key)));
  metric.value = store.state.metric;
  const offs = [
    listen(metric, 'change', () => session.metric(metric.value)),
    listen(box, 'click', (e) => { const cell = cellOf(e); if (cell) openCell(cell); }),
    listen(box, 'keydown', onKey),
    store.on(SWEEP_EVENTS.sweep, ({ fresh }) => { if (fresh) { shown += 1; showPlots(); } }),
    store.on(SWEEP_EVENTS.finished, ({ sweep }) => {
      if (!sweep.links?.results) showPlots(el('p', { className: 'empty', text: `The sweep is ${sweep.status}: no results to show.` }));
    }),
    store.on(SWEEP_EVENTS.grid, draw),
  ];
  return {
    destroy() {
      offs.forEach((off) => off());
      for (const frame of frames) cancelAnimationFrame(frame);
      frames.clear();
      shown += 1;
      showPlots();
    },
  };
}

// The sweep page: define a sweep (base preset, axes in the syntax of `pm1r sweep --axis`, Monte Carlo spreads), start
// it through POST /api/sweeps, follow its progress, and draw one metric per configuration for every lane side by
// side: a heat map for two axes, a line for one. A click on a configuration opens it in the live view, whose URL
// carries the preset and the overrides (scenario.js's share link).

import { announcer } from './announce.js';
import { ApiError, apiUrl, NetworkError, onTokenRefused, request } from './api.js';
import { forgetCredential, loadCredential } from './classroom.js';
import { carryToken } from './downloads.js';
import { explain } from './refusals.js';
import { laneColor, laneTitle, METRICS, SWEEP_FINISHED } from './catalog.js';
import { LANE_PARAMS, SCENARIO_FIELDS } from './fields.js';
import { byId as $, el, svg } from './dom.js';
import { distr, loadUPlot, PlotSet, sig } from './plot.js';
import { pageAddress } from './router.js';
import { encodeShare } from './scenario.js';
import { expose } from './testapi.js';

const POLL_MS = 300;
const SAY_EVERY_MS = 5000; // the progress, spoken: on change, at most this often
const VIRIDIS = ['#440154', '#3b528b', '#21918c', '#5ec962', '#fde725'];
const DEFAULT_AXES = [['lanes.adrc.omega', '50:600:12'], ['lanes.adrc.n_ext', '1,2,3']];

const state = {
  presets: [],
  sweep: null, // the sweep on screen, as GET /api/sweeps/{id} gives it
  grid: null, // its grid for the chosen metric
  metric: 'iae',
  timer: null,
  drawn: 0, // plots drawn (the tests wait for it)
  plots: new PlotSet(), // the line plots on screen, destroyed before the next are drawn
};

// ---- the API (the sweep endpoints, through api.js's request) ---------------------------------------------------------

const sweeps = {
  presets: () => request('GET', 'presets'),
  create: (body) => request('POST', 'sweeps', { body }),
  get: (id) => request('GET', `sweeps/${id}`),
  list: () => request('GET', 'sweeps', { params: { limit: 20 } }),
  cancel: (id) => request('POST', `sweeps/${id}/cancel`),
  grid: (id, metric) => request('GET', `sweeps/${id}/grid`, { params: { metric } }),
};

// ---- the form ------------------------------------------------------------------------------------------------------

/** Every path the live view has a control for, as suggestions for an axis. */
function fillPaths() {
  const paths = [];
  for (const [lane, params] of Object.entries(LANE_PARAMS)) {
    for (const p of params) if (p.kind !== 'select') paths.push(`lanes.${lane}.${p.key}`);
  }
  for (const fields of Object.values(SCENARIO_FIELDS)) for (const f of fields) if (f.kind !== 'select') paths.push(f.path);
  paths.push('plant.J', 'plant.f_c', 'plant.f_v', 'plant.R', 'ts');
  $('paths').replaceChildren(...[...new Set(paths)].map((p) => el('option', { value: p })));
}

function addAxis(path = '', values = '') {
  const rows = $('axes').children.length;
  const row = el('div', { className: 'axis-row', 'data-axis': String(rows) }, [
    el('input', { type: 'text', className: 'axis-path', list: 'paths', value: path, placeholder: 'lanes.adrc.omega',
      'aria-label': `axis ${rows + 1}: field`, spellcheck: 'false' }),
    el('input', { type: 'text', className: 'axis-values', value: values, placeholder: '50:600:12',
      'aria-label': `axis ${rows + 1}: values`, spellcheck: 'false' }),
    el('button', { type: 'button', className: 'axis-remove', title: 'Remove this axis', text: '×' }),
  ]);
  row.querySelector('.axis-remove').addEventListener('click', () => { row.remove(); countRuns(); });
  row.addEventListener('input', countRuns);
  $('axes').append(row);
  countRuns();
}

function axisRows() {
  return [...$('axes').querySelectorAll('.axis-row')].map((row) => ({
    row, path: row.querySelector('.axis-path').value.trim(), values: row.querySelector('.axis-values').value.trim(),
  })).filter((a) => a.path || a.values);
}

function monteCarlo() {
  const text = $('monte-carlo').value.trim();
  return $('mc-box').open && text ? text : null;
}

/** How many values an axis text gives (null when it cannot tell: the server will). */
function axisLength(text) {
  if (/^\[/.test(text)) { try { return JSON.parse(text).length; } catch { return null; } }
  const parts = text.split(':');
  if (!text.includes(',') && (parts.length === 3 || parts.length === 4)) return Number.parseInt(parts[2], 10) || null;
  return text ? text.split(',').length : null;
}

function countRuns() {
  const lengths = axisRows().map((a) => axisLength(a.values));
  const samples = monteCarlo() ? Number($('samples').value) || 1 : 1;
  const configs = lengths.reduce((n, l) => (n === null || l === null ? null : n * l), 1);
  $('runs-count').textContent = configs === null ? ''
    : `${configs} configuration(s) × ${samples} sample(s) = ${configs * samples} runs, each with every lane of the preset`;
}

function requestBody() {
  const body = { preset: $('preset').value, overrides: {}, axes: axisRows().map((a) => `${a.path}=${a.values}`) };
  const duration = $('duration').value.trim();
  if (duration) body.overrides.duration = Number(duration);
  const mc = monteCarlo();
  if (mc) {
    body.monte_carlo = [mc];
    body.samples = Number($('samples').value);
    body.seed = Number($('seed').value);
  }
  return body;
}

function clearErrors() {
  $('form-error').hidden = true;
  document.querySelectorAll('#sweep-form .invalid').forEach((n) => n.classList.remove('invalid'));
}

/** The server's 422 in words, and the field it names marked. */
/** An error in words; in class mode a refusal (401, 403, 429) with what to do (refusals.js). */
let refusedRole = null; // the role of a token the server no longer took (it is forgotten at once)
function words(err) {
  const refused = err instanceof ApiError ? explain(err, { role: loadCredential()?.role ?? refusedRole }) : null;
  if (refused?.rejoin) return `${refused.text} (The join screen is on the Live view.)`;
  return refused ? refused.text : err.message;
}

function showFormError(err) {
  const detail = err instanceof ApiError || err instanceof NetworkError ? words(err) : String(err);
  $('form-error').textContent = detail;
  $('form-error').hidden = false;
  for (const a of axisRows()) if (a.path && detail.includes(`axis ${a.path} `)) a.row.classList.add('invalid');
  const fields = { 'Monte Carlo': 'monte_carlo', samples: 'samples', seed: 'seed', duration: 'duration', preset: 'preset' };
  for (const [needle, path] of Object.entries(fields)) {
    if (detail.startsWith(needle) || detail.includes(`${needle}:`) || detail.includes(`${needle} =`)) {
      document.querySelector(`#sweep-form [data-path="${path}"]`)?.classList.add('invalid');
    }
  }
}

function fillForm(sweep) {
  if (sweep.preset && state.presets.some((p) => p.name === sweep.preset)) $('preset').value = sweep.preset;
  $('duration').value = sweep.overrides?.duration ?? '';
  $('axes').replaceChildren();
  for (const a of sweep.axes) addAxis(a.path, a.values.map((v) => (typeof v === 'string' ? v : JSON.stringify(v))).join(','));
  const mc = sweep.monte_carlo.map((m) => `${m.path}=${m.distribution === 'normal' ? 'normal:' : ''}${m.mode}:${m.spread}`);
  $('mc-box').open = mc.length > 0;
  $('monte-carlo').value = mc.join(',');
  $('samples').value = String(sweep.samples);
  $('seed').value = String(sweep.seed);
  describePreset();
  countRuns();
}

function describePreset() {
  $('preset-description').textContent = state.presets.find((p) => p.name === $('preset').value)?.description ?? '';
}

// ---- running and following -----------------------------------------------------------------------------------------

async function start(event) {
  event.preventDefault();
  clearErrors();
  $('btn-run').disabled = true;
  try {
    const sweep = await sweeps.create(requestBody());
    pageAddress().set({ hash: `#sweep=${sweep.id}` });
    follow(sweep);
  } catch (err) {
    showFormError(err);
    $('btn-run').disabled = false;
  }
}

function follow(sweep) {
  clearTimeout(state.timer);
  state.sweep = sweep;
  state.grid = null;
  showPlots();
  showProgress(sweep);
  if (SWEEP_FINISHED.has(sweep.status)) { finished(sweep); return; }
  $('btn-run').disabled = true;
  $('btn-cancel').disabled = false;
  const tick = async () => {
    try {
      const now = await sweeps.get(sweep.id);
      if (state.sweep?.id !== sweep.id) return;
      state.sweep = now;
      showProgress(now);
      if (SWEEP_FINISHED.has(now.status)) { finished(now); return; }
    } catch (err) {
      showBanner(words(err));
    }
    state.timer = setTimeout(tick, POLL_MS);
  };
  state.timer = setTimeout(tick, POLL_MS);
}

const seconds = (s) => (s === null || s === undefined ? '–' : s < 60 ? `${s.toFixed(1)} s` : `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`);

let said = null; // the announcer of the progress

function showProgress(s) {
  $('sweep-status').dataset.status = s.status;
  $('status-text').textContent = s.status;
  $('done').textContent = String(s.done);
  $('total').textContent = String(s.total);
  $('bar').max = s.total || 1;
  $('bar').value = s.done;
  $('rate').textContent = s.rate ? s.rate.toPrecision(3) : '–';
  $('eta').textContent = seconds(s.eta);
  $('sweep-message').textContent = [s.message, `on ${s.backend}`].filter(Boolean).join(' · ');
  said ??= announcer($('sweep-said'), { everyMs: SAY_EVERY_MS });
  said.say(`Sweep ${s.status}: ${s.done} of ${s.total} runs${s.message ? `. ${s.message}` : ''}`);
}

async function finished(sweep) {
  $('btn-run').disabled = false;
  $('btn-cancel').disabled = true;
  refreshList();
  const box = $('downloads');
  // a completed sweep has results; so has one cancelled (or interrupted) after some runs: those runs
  box.hidden = !sweep.links?.results;
  if (!sweep.links?.results) {
    showPlots(el('p', { className: 'empty', text: `The sweep is ${sweep.status}: no results to show.` }));
    return;
  }
  box.replaceChildren(el('span', { text: 'Table:' }), ...['csv', 'parquet', 'json'].map((format) =>
    el('a', { className: 'button', href: apiUrl(`sweeps/${sweep.id}/results`, { format }).href, text: format.toUpperCase(),
      download: format === 'json' ? null : `sweep-${sweep.id}.${format}` })));
  await drawGrid();
}

async function cancel() {
  if (!state.sweep) return;
  $('btn-cancel').disabled = true;
  try {
    follow(await sweeps.cancel(state.sweep.id));
  } catch (err) {
    showBanner(words(err));
  }
}

// ---- plots -----------------------------------------------------------------------------------------------------------

function rgbAt(t) {
  const x = Math.min(1, Math.max(0, t)) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(x));
  const mix = (a, b) => Math.round(a + (b - a) * (x - i));
  const rgb = (hex) => [1, 3, 5].map((k) => parseInt(hex.slice(k, k + 2), 16));
  const [a, b] = [rgb(VIRIDIS[i]), rgb(VIRIDIS[i + 1])];
  return [mix(a[0], b[0]), mix(a[1], b[1]), mix(a[2], b[2])];
}

const colour = (t) => `rgb(${rgbAt(t).join(', ')})`;

/** WCAG 2.1's relative luminance of an sRGB colour [0-255 each]. */
function luminance(rgb) {
  const [r, g, b] = rgb.map((c) => { const s = c / 255; return s <= 0.04045 ? s / 12.92 : ((s + 0.055) / 1.055) ** 2.4; });
  return 0.2126 * r + 0.7152 * g + 0.0722 * b;
}

/** Black or white, whichever stands out more on `rgb`: 4.58:1 or more on any colour (WCAG 1.4.3 asks 4.5:1). */
export function inkOn(rgb) {
  const l = luminance(rgb);
  return (l + 0.05) / 0.05 >= 1.05 / (l + 0.05) ? '#000' : '#fff';
}

const label = (v) => (typeof v === 'number' ? sig(v, 4) : typeof v === 'string' ? v : JSON.stringify(v));
const num = (v) => (v === null || v === undefined ? 'failed' : sig(v, 3));

/** One shared colour scale for every lane (log when the values span more than a factor of 100). */
function scale(grid) {
  const values = Object.values(grid.lanes).flatMap((l) => [l.z].flat(3)).filter((v) => v !== null && Number.isFinite(v));
  const lo = Math.min(...values);
  const hi = Math.max(...values);
  const log = values.length > 0 && lo > 0 && hi / lo > 100;
  const at = (v) => {
    if (!values.length || hi === lo) return 0.5;
    return log ? Math.log(v / lo) / Math.log(hi / lo) : (v - lo) / (hi - lo);
  };
  return { lo, hi, log, at, empty: !values.length };
}

/** The live view's URL for one configuration: the sweep's preset and overrides, and the axis values of that cell. */
export function liveLink(sweep, values) {
  const overrides = { ...(sweep.overrides ?? {}) };
  sweep.axes.forEach((axis, k) => { overrides[axis.path] = values[k]; });
  return `./#${encodeShare({ preset: sweep.preset, overrides })}`;
}

function openConfig(values) {
  location.assign(liveLink(state.sweep, values));
}

/** Where an arrow key (or Home, End) moves from cell (i, j) of an n0 × n1 map: axis 0 across, axis 1 upwards. */
const STEPS = {
  ArrowRight: (i, j, n0) => [Math.min(n0 - 1, i + 1), j],
  ArrowLeft: (i, j) => [Math.max(0, i - 1), j],
  ArrowUp: (i, j, n0, n1) => [i, Math.min(n1 - 1, j + 1)],
  ArrowDown: (i, j) => [i, Math.max(0, j - 1)],
  Home: (i, j) => [0, j],
  End: (i, j, n0) => [n0 - 1, j],
};

/** The roving tab stop: `cell` takes it (and the focus) from the others of its map. */
function rove(cells, cell) {
  for (const c of cells.flat()) c.setAttribute('tabindex', c === cell ? '0' : '-1');
  cell.focus();
}

function heatMap(lane, data, grid, sc) {
  const [ax0, ax1] = grid.axes;
  const [n0, n1] = grid.shape;
  const W = 460;
  const H = 320;
  const m = { l: 64, r: 8, t: 8, b: 46 };
  const cw = (W - m.l - m.r) / n0;
  const ch = (H - m.t - m.b) / n1;
  const root = svg('svg', { viewBox: `0 0 ${W} ${H}`, class: 'heat', 'data-lane': lane, role: 'group',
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
      const x = m.l + i * cw;
      const y = H - m.b - (j + 1) * ch;
      const said = `${ax0.path} = ${label(ax0.values[i])}, ${ax1.path} = ${label(ax1.values[j])}: `
        + `${grid.metric} ${v === null && data.cancelled ? 'failed or not run' : num(v)}${grid.samples > 1 && v !== null ? ` (${num(data.low[i][j])} … ${num(data.high[i][j])})` : ''}`;
      // a button for the keyboard too: the map is one tab stop, the arrows move between its cells, Enter or Space
      // opens one; the ink (black or white) of its number and of its focus outline stands out on its fill
      const ink = v === null ? '#000' : inkOn(rgbAt(sc.at(v)));
      const rect = svg('rect', { x, y, width: cw, height: ch,
        class: `${v === null ? 'cell failed' : 'cell'} ${ink === '#000' ? 'on-light' : 'on-dark'}`,
        'data-i': i, 'data-j': j, tabindex: i === 0 && j === 0 ? 0 : -1, role: 'button',
        'aria-label': `${said}: open in the live view` });
      if (v !== null) rect.setAttribute('fill', colour(sc.at(v)));
      rect.append(svg('title', {}, `${said} — click to open in the live view`));
      const open = () => openConfig([ax0.values[i], ax1.values[j]]);
      rect.addEventListener('click', open);
      rect.addEventListener('keydown', (e) => {
        if (e.key === 'Enter' || e.key === ' ') { e.preventDefault(); open(); return; }
        const to = STEPS[e.key]?.(i, j, n0, n1);
        if (!to) return;
        e.preventDefault();
        rove(cells, cells[to[0]][to[1]]);
      });
      cells[i].push(rect);
      root.append(rect);
      if (v !== null && cw >= 6.2 * num(v).length + 4 && ch >= 13) { // the number, where it fits in its cell
        root.append(svg('text', { x: x + cw / 2, y: y + ch / 2 + 3, 'text-anchor': 'middle', class: 'value',
          fill: ink, style: `fill: ${ink}` }, num(v)));
      }
    }
  }
  ax0.values.forEach((v, i) => {
    if (i % every0) return;
    root.append(svg('text', { x: m.l + (i + 0.5) * cw, y: H - m.b + 14, 'text-anchor': 'middle' }, label(v)));
  });
  ax1.values.forEach((v, j) => {
    if (j % every1) return;
    root.append(svg('text', { x: m.l - 6, y: H - m.b - (j + 0.5) * ch + 4, 'text-anchor': 'end' }, label(v)));
  });
  root.append(svg('text', { x: m.l + (W - m.l - m.r) / 2, y: H - 8, 'text-anchor': 'middle' }, ax0.path));
  root.append(svg('text', { x: 12, y: m.t + (H - m.t - m.b) / 2, 'text-anchor': 'middle',
    transform: `rotate(-90 12 ${m.t + (H - m.t - m.b) / 2})` }, ax1.path));
  return root;
}

/** Whether an axis or a Monte Carlo field of the sweep changes `lane` (a setting of another lane does not). */
function touches(grid, lane) {
  const paths = [...grid.axes.map((a) => a.path), ...(state.sweep?.monte_carlo ?? []).map((m) => m.path)];
  return paths.some((p) => !p.startsWith('lanes.') || p === `lanes.${lane}` || p.startsWith(`lanes.${lane}.`));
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
    if (!touches(grid, lane)) {
      figures.push(figure(lane, data, unchanged(lane, data, grid)));
      continue;
    }
    const box = el('div', { className: 'line-plot' });
    const stroke = laneColor(lane, data.controller);
    const series = [{ label: axis.path }, { label: grid.metric, stroke, width: 2, points: { show: true, size: 6 } }];
    const rows = [xs, data.z];
    if (grid.samples > 1) {
      series.push({ label: 'min', stroke, dash: [4, 4], width: 1 }, { label: 'max', stroke, dash: [4, 4], width: 1 });
      rows.push(data.low, data.high);
    }
    figures.push(figure(lane, data, box));
    requestAnimationFrame(() => {
      if (!box.isConnected) return; // replaced before it was drawn
      const plot = state.plots.add(new uPlot({
        width: Math.max(300, box.clientWidth || 420), height: 280, series,
        scales: { x: { time: false, distr: distr(numeric && axis.kind === 'log') } },
        axes: [{ label: axis.path, values: numeric ? undefined : (_, ticks) => ticks.map((t) => label(axis.values[t] ?? '')) }, { label: grid.metric }],
      }, rows, box));
      plot.over.addEventListener('click', () => {
        const i = plot.cursor.idx;
        if (i !== null && i !== undefined) openConfig([axis.values[i]]);
      });
      box.dataset.points = String(xs.length);
    });
  }
  return figures;
}

/** Put `parts` where the plots go, the line plots there before destroyed (uPlot keeps listeners until then). */
function showPlots(...parts) {
  state.plots.destroy();
  $('plots').replaceChildren(...parts);
}

async function drawGrid() {
  const sweep = state.sweep;
  if (!sweep || !sweep.links?.results) return;
  let grid;
  try {
    grid = await sweeps.grid(sweep.id, state.metric);
  } catch (err) {
    showBanner(words(err));
    return;
  }
  if (state.sweep?.id !== sweep.id) return;
  state.grid = grid;
  const sc = scale(grid);
  let parts;
  if (grid.axes.length === 2) {
    parts = Object.entries(grid.lanes).map(([lane, data]) => figure(lane, data,
      touches(grid, lane) ? heatMap(lane, data, grid, sc) : unchanged(lane, data, grid)));
    parts.push(ramp(sc, grid));
  } else if (grid.axes.length === 1) {
    parts = await linePlots(grid);
  } else {
    parts = [el('p', { className: 'empty', text: `This sweep has ${grid.axes.length} axes: a heat map shows two, a line one. `
      + 'Download the table to look at it another way.' })];
  }
  showPlots(...parts);
  state.drawn += 1;
  document.body.dataset.drawn = String(state.drawn);
}

// ---- the list of sweeps ------------------------------------------------------------------------------------------------

async function refreshList() {
  let page;
  try {
    page = await sweeps.list();
  } catch (err) {
    showBanner(words(err));
    return;
  }
  if (!page.items.length) {
    $('sweep-list').replaceChildren(el('p', { className: 'empty', text: 'No sweeps yet.' }));
    return;
  }
  const rows = page.items.map((s) => {
    const open = el('button', { type: 'button', text: 'Open' });
    open.addEventListener('click', () => openSweep(s.id));
    return el('tr', { 'data-id': s.id, className: s.id === state.sweep?.id ? 'open' : null }, [
      el('td', { text: s.created.replace('T', ' ').slice(0, 19) }),
      el('td', { text: s.preset ?? s.name }),
      el('td', { text: s.axes.map((a) => `${a.path} (${a.values.length})`).join(' × ') || '–' }),
      el('td', { text: `${s.done}/${s.total}` }),
      el('td', { text: s.status }),
      el('td', {}, [open]),
    ]);
  });
  $('sweep-list').replaceChildren(el('table', {}, [
    el('thead', {}, [el('tr', {}, ['When', 'Preset', 'Axes', 'Runs', 'Status', ''].map((t) => el('th', { text: t })))]),
    el('tbody', {}, rows),
  ]));
}

async function openSweep(id) {
  try {
    const sweep = await sweeps.get(id);
    pageAddress().set({ hash: `#sweep=${id}` });
    fillForm(sweep);
    follow(sweep);
  } catch (err) {
    showBanner(words(err));
  }
}

function showBanner(text) {
  $('banner').textContent = text;
  $('banner').hidden = false;
}

// ---- start-up ----------------------------------------------------------------------------------------------------------

async function boot() {
  fillPaths();
  // class mode: a token the server no longer takes is forgotten (the Live view asks to join again); downloads
  // carry the token
  onTokenRefused(() => { refusedRole = loadCredential()?.role ?? refusedRole; forgetCredential(); });
  carryToken(document, { onError: (err) => showBanner(words(err)) });
  $('metric').replaceChildren(...METRICS.map((c) => new Option(`${c.label} [${c.unit}]`, c.key)));
  $('metric').value = state.metric;
  $('metric').addEventListener('change', () => { state.metric = $('metric').value; drawGrid(); });
  $('btn-add-axis').addEventListener('click', () => addAxis());
  $('sweep-form').addEventListener('submit', start);
  $('sweep-form').addEventListener('input', countRuns);
  $('mc-box').addEventListener('toggle', countRuns);
  $('btn-cancel').addEventListener('click', cancel);
  $('btn-refresh').addEventListener('click', refreshList);
  $('preset').addEventListener('change', describePreset);
  for (const [path, values] of DEFAULT_AXES) addAxis(path, values);
  try {
    state.presets = await sweeps.presets();
    $('preset').replaceChildren(...state.presets.map((p) => new Option(p.name, p.name)));
    $('preset').value = state.presets.some((p) => p.name === 'C3') ? 'C3' : state.presets[0]?.name;
    describePreset();
    $('banner').hidden = true;
  } catch (err) {
    showBanner(err instanceof NetworkError ? `${err.message}; reload the page once the server is up.` : words(err));
  }
  const wanted = /^#sweep=([0-9a-f]{16})$/.exec(location.hash);
  if (wanted) await openSweep(wanted[1]);
  await refreshList();
  document.body.dataset.ready = '1';
}

expose('pm1rSweep', { sweep: () => state.sweep });

boot();

// The dashboard: loads the presets, keeps the scenario being edited, starts and steers live runs, draws their
// stream, and opens finished runs from the history.

import { AnalysisPanel } from './analysis.js';
import { api, ApiError, NetworkError, setToken, token } from './api.js';
import { Arms } from './arm.js';
import { Charts } from './charts.js';
import { LANE_TITLES, LANES, RUN_BAD } from './catalog.js';
import { Controls } from './controls.js';
import { el } from './dom.js';
import { DRAWN, eventLabel, RunData } from './frames.js';
import { History } from './history.js';
import { presetNote, renderLearn } from './learn.js';
import { lessonFromUrl, Lessons } from './lessons.js';
import { MetricsTable } from './metrics.js';
import { fmt, loadUPlot } from './plot.js';
import { applyOverrides, clone, decodeShare, diffOverrides, encodeShare, errorField, getPath, setPath } from './scenario.js';
import { RunStream, streamUrl } from './socket.js';
import { expose } from './testapi.js';

const $ = (id) => document.getElementById(id);
const TARGET_POINTS = 10000; // per signal over a whole run: keeps the stream and the charts light
const PATCH_DELAY_MS = 120; // a dragged slider sends at most one change per this
const WAIT_POLL_MS = 1000; // a queued run is asked why it waits this often

const state = {
  presets: [],
  limits: { max_realtime_factor: 1000 },
  presetName: null,
  base: null, // the preset's scenario, as the server gave it
  scenario: null, // what the controls show, sent as the preset plus overrides
  laneStore: {}, // every lane's settings, also of lanes switched off
  demoLanes: null, // the demo's lanes: where a lane the preset lacks starts from
  pace: '1',
  run: null, // RunData of the run on screen
  compare: null, // RunData drawn dashed beside it
  stream: null,
  phase: 'idle', // idle | starting | running | paused | finished
  pending: {},
  pendingTimer: null,
  waiting: null, // why the run on screen is queued: { reason, seconds, at } (at: when the page was told)
  waitTimer: null,
  dirty: false,
  cursorIdx: null,
  hidden: new Set(), // lanes of the run on screen switched off: not drawn, not in the table
  laneNotes: {}, // lane -> a line under its title about switching it during a run
  viewer: null, // the Rerun web viewer the server runs (pm1r serve --rerun), if any
  viewerWeb: null, // that viewer's page, without a recording named (health.rerun.web)
};

let charts = null;
const arms = new Arms($('arms'));
const metrics = new MetricsTable($('metrics'));
const controls = new Controls({ onChange, onLane });
const analysis = new AnalysisPanel($('analysis'));
const history = new History($('history-list'), { onOpen: openRun, onOverlay: overlayRun, onError: apiFailed });
const lessons = new Lessons({ root: $('lesson'), button: $('btn-lessons'), loadScenario: loadPreset,
  getRun: () => state.run, getPhase: () => state.phase, onError: apiFailed });

// ---- start-up --------------------------------------------------------------------------------------------------

function boot() {
  wireButtons();
  wireKeys();
  if (localStorage.getItem('pm1r-big') === '1') setBig(true);
  renderLearn($('learn'));
  metrics.show([]);
  loadCharts();
  load();
}

/** Presets, limits and the shared setup from the server; again once it answers, if it did not at first. */
async function load() {
  try {
    const [presets, health] = await Promise.all([api.presets(), api.health()]);
    state.presets = presets;
    state.limits = health.limits ?? state.limits;
    showViewer(health.rerun?.viewer);
    state.viewerWeb = webUrl(health.rerun?.web);
    const select = $('preset');
    select.replaceChildren(...presets.map((p) => new Option(p.name, p.name)));
    const shared = decodeShare(location.hash);
    const fallback = presets.find((p) => p.default)?.name ?? presets[0]?.name;
    const name = presets.some((p) => p.name === shared.preset) ? shared.preset : fallback;
    if (shared.pace) state.pace = String(shared.pace);
    $('pace').value = ['1', '2', '5', 'max'].includes(state.pace) ? state.pace : '1';
    state.pace = $('pace').value;
    const lessonId = lessonFromUrl(location.href); // ?lesson=ID opens that lesson
    if (!(lessonId && await lessons.start(lessonId))) await loadPreset(name, shared.overrides);
    hideBanner();
  } catch (err) {
    apiFailed(err);
  }
  history.refresh();
  document.body.dataset.ready = '1';
}

async function loadCharts() {
  const uPlot = await loadUPlot();
  if (!uPlot) {
    $('charts').replaceChildren(el('div', { className: 'missing' }, [
      el('strong', { text: 'The charts need uPlot, which is not installed.' }),
      el('p', {}, ['Run ', el('code', { text: 'npm install' }), ' in ', el('code', { text: 'web/' }), ' (or ',
        el('code', { text: 'make run' }), '), then reload this page. Everything else works without it.'])]));
    return;
  }
  charts = new Charts($('charts'), uPlot, {
    onCursor: (idx) => { state.cursorIdx = idx; if (state.run?.finished) arms.show(state.run, idx); },
    onZoom: () => { $('follow').checked = false; },
  });
  if (state.run) charts.setRuns([state.run, state.compare], state.chartOptions);
  else preview();
  redrawAll();
}

/** Load a preset into the controls, with the overrides of a shared link on top. */
async function loadPreset(name, overrides = {}) {
  const [base, demo] = await Promise.all([api.preset(name), state.demoLanes ? null : api.preset('demo').catch(() => null)]);
  if (demo) state.demoLanes = demo.lanes;
  state.presetName = name;
  state.base = base;
  state.scenario = applyOverrides(base, overrides);
  // Lanes the preset lacks start from the demo's settings, with the preset's own gains where it has them.
  const first = Object.values(base.lanes)[0] ?? {};
  state.laneStore = {};
  for (const lane of LANES) {
    const fallback = clone(state.demoLanes?.[lane] ?? { controller: lane });
    state.laneStore[lane] = clone(state.scenario.lanes[lane] ?? base.lanes[lane])
      ?? { ...fallback, kp: first.kp ?? fallback.kp, kd: first.kd ?? fallback.kd };
  }
  $('preset').value = name;
  const summary = state.presets.find((p) => p.name === name);
  $('preset-description').textContent = summary?.description ?? base.description ?? '';
  $('preset-hint').replaceChildren(el('strong', { text: 'What to look for:' }), ` ${presetNote(name)}`);
  controls.clearErrors();
  controls.show(state.scenario, state.laneStore);
  renderLearn($('learn'), name);
  updateShare();
  preview();
}

/** Before the first run: empty charts and arms at rest for the lanes switched on, so the page shows what is coming. */
function preview() {
  if (state.run || !state.scenario) return;
  const sc = state.scenario;
  state.placeholder = new RunData({ lanes: Object.keys(sc.lanes ?? {}), duration: sc.duration, ts: sc.ts });
  const controllers = Object.fromEntries(Object.entries(sc.lanes ?? {}).map(([lane, l]) => [lane, l.controller]));
  state.chartOptions = { controllers, uMax: sc.plant?.u_max ?? null, showTrue: sc.disturbance?.where === 'output' };
  charts?.setRuns([state.placeholder], state.chartOptions);
  arms.setLanes(Object.keys(sc.lanes ?? {}), { controllers });
}

// ---- editing -----------------------------------------------------------------------------------------------------

function onChange(path, value) {
  const parts = path.split('.');
  let patch = live();
  if (parts[0] === 'lanes') {
    const lane = parts[1];
    state.laneStore[lane] = setPath(state.laneStore[lane], parts.slice(2).join('.'), value);
    // The live run gets the change when it has the lane, also one hidden on the page (it still computes it);
    // a lane switched off keeps its settings aside until it is switched on again.
    patch = patch && state.run.lanes.includes(lane);
    controls.clearError(path);
    if (!state.scenario.lanes?.[lane]) {
      if (patch) queuePatch({ [path]: value });
      return;
    }
  }
  state.scenario = setPath(state.scenario, path, value);
  controls.clearError(path);
  if (/\.extra$/.test(path)) controls.show(state.scenario, state.laneStore); // a term added or removed
  else controls.refreshUnits(state.scenario);
  updateShare();
  if (patch) queuePatch({ [path]: value });
}

/**
 * A lane switched on or off. The next run has exactly the lanes switched on; the run on screen hides a lane
 * switched off at once and shows it again when it is switched back on. A running run cannot add a lane, so a
 * lane it lacks says that it joins at the next start.
 */
function onLane(lane, on) {
  state.scenario = setPath(state.scenario, `lanes.${lane}`, on ? state.laneStore[lane] : null);
  controls.clearError(`lanes.${lane}`);
  controls.clearError('lanes');
  updateShare();
  const run = state.run;
  const inRun = Boolean(run && (run.lanes.includes(lane) || state.compare?.lanes.includes(lane)));
  if (on) state.hidden.delete(lane);
  else if (inRun) state.hidden.add(lane);
  delete state.laneNotes[lane];
  const name = LANE_TITLES[lane] ?? lane;
  if (run && live()) {
    if (on && !inRun) {
      state.laneNotes[lane] = `${name} was not in this run when it started, and a running run cannot add a lane: `
        + `press Restart (R) to run it with ${name}.`;
    } else if (!on && inRun) {
      state.laneNotes[lane] = `Hidden: the run goes on computing ${name}; Restart (R) runs without it.`;
    }
  }
  laneStatuses(run);
  if (run) applyHidden();
  else preview();
}

/** Draw the run on screen without the lanes switched off. */
function applyHidden() {
  charts?.setHidden(state.hidden);
  const lanes = (state.run?.lanes ?? []).filter((lane) => !state.hidden.has(lane));
  arms.setLanes(lanes, state.armOptions);
  redrawAll();
}

const live = () => state.phase === 'running' || state.phase === 'paused';

function queuePatch(overrides) {
  Object.assign(state.pending, overrides);
  if (state.pendingTimer) return;
  state.pendingTimer = setTimeout(sendPatch, PATCH_DELAY_MS);
}

async function sendPatch() {
  state.pendingTimer = null;
  const overrides = state.pending;
  state.pending = {};
  if (!live() || !state.run || !Object.keys(overrides).length) return;
  const { realtime_factor: pace, ...rest } = overrides;
  const body = { overrides: rest };
  if (pace !== undefined) body.realtime_factor = pace;
  try {
    const answer = await api.patch(state.run.id, body);
    if (answer.duration) state.run.duration = answer.duration;
    if (answer.event) {
      state.run.addEvents([answer.event]);
      redrawAll();
    }
  } catch (err) {
    const paths = Object.keys(rest);
    showApiError(err, paths.length ? paths[0] : 'pace');
  }
}

function updateShare() {
  analysis.update(state.scenario); // every change of the scenario passes here
  if (!state.base) return;
  const hash = encodeShare({ preset: state.presetName, overrides: diffOverrides(state.base, state.scenario), pace: state.pace });
  window.history.replaceState(null, '', `#${hash}`);
  $('share-url').value = location.href;
}

// ---- runs --------------------------------------------------------------------------------------------------------

function paceValue() {
  return state.pace === 'max' ? state.limits.max_realtime_factor ?? 1000 : Number(state.pace);
}

async function start(retried = false) {
  if (state.phase === 'starting' || live() || !state.base) return;
  controls.clearErrors();
  hideRunError();
  const lanes = Object.keys(state.scenario.lanes ?? {});
  if (!lanes.length) {
    controls.showError('lanes', 'Switch on at least one controller: a run needs a lane.');
    return;
  }
  setPhase('starting');
  const overrides = diffOverrides(state.base, state.scenario);
  const sent = clone(state.scenario);
  const sentPace = state.pace;
  let run;
  try {
    run = await api.createRun({ preset: state.presetName, overrides, mode: 'live', realtime_factor: paceValue() });
  } catch (err) {
    setPhase(state.run?.finished ? 'finished' : 'idle');
    // A server with PM1R_API_TOKEN: ask for it once, then start again with it.
    if (err instanceof ApiError && err.status === 401 && !retried && askToken(err.detail)) {
      await start(true);
      return;
    }
    showApiError(err, null);
    return;
  }
  const sc = run.scenario;
  state.links = run.links;
  if (run.links?.viewer) showViewer(run.links.viewer);
  const every = Math.max(1, Math.ceil(sc.duration / sc.ts / TARGET_POINTS));
  state.compare = null;
  state.run = new RunData({ id: run.id, lanes: Object.keys(sc.lanes), status: run.status, duration: sc.duration, ts: sc.ts });
  showRun(sc);
  $('viewing').hidden = true;
  openStream(run.id, every);
  setPhase('running');
  followWait(run);
  // What was changed while the run was being created goes to it now (a queued run takes changes too).
  const missed = Object.fromEntries(Object.entries(diffOverrides(sent, state.scenario))
    .filter(([path]) => !/^lanes\.[^.]+$/.test(path))); // a lane switched on or off joins at the next start
  if (state.pace !== sentPace) missed.realtime_factor = paceValue();
  if (Object.keys(missed).length) queuePatch(missed);
}

/** While the run on screen is queued, ask the server why, each second, and say it in the status line. */
function followWait(run) {
  clearTimeout(state.waitTimer);
  const shown = state.run;
  const told = (answer) => {
    // the server may know it started before the stream's first samples say so
    if (shown.status === 'queued' && ['running', 'paused'].includes(answer.status)) shown.status = answer.status;
    state.waiting = answer.status === 'queued' && answer.waiting ? { ...answer.waiting, at: Date.now() } : null;
    statusLine();
    return answer.status === 'queued';
  };
  const poll = async () => {
    if (state.run !== shown || shown.status !== 'queued') {
      state.waiting = null;
      statusLine();
      return;
    }
    let again = true;
    try {
      again = told(await api.run(shown.id));
    } catch {
      statusLine(); // the server did not answer: the same reason, counting on
    }
    if (again) state.waitTimer = setTimeout(poll, WAIT_POLL_MS);
  };
  if (told(run)) state.waitTimer = setTimeout(poll, WAIT_POLL_MS);
}

function openStream(id, every) {
  state.stream?.close();
  const url = streamUrl(document.baseURI, id, { history: 'true', every, signals: DRAWN.join(','), token: token() || null });
  state.stream = new RunStream(url, {
    onFrame: (frame) => {
      if (!state.run || state.run.id !== id) return;
      state.run.apply(frame);
      // Pause and resume are this page's own actions (a chunk already on its way may still say 'running').
      if (frame.type === 'end') finished();
      state.dirty = true;
    },
    onState: (s, detail) => {
      if (s === 'open') hideBanner();
      else if (s === 'reconnecting') showBanner(`The connection to the server was lost. Reconnecting in ${detail} s; the charts resume where the run is.`);
      else if (s === 'refused') showRunError(`The server refused the stream: ${detail}`);
    },
  });
  state.stream.open();
}

function finished() {
  setPhase('finished');
  const run = state.run;
  const bad = RUN_BAD.has(run.status);
  const msg = run.message || (run.status === 'stopped' ? `Stopped at t = ${fmt(run.tReached, 3)} s.` : '');
  if (bad || msg) showRunError(`Run ${run.status}${msg ? `: ${msg}` : ''}`, !bad);
  laneStatuses(run);
  showDownloads(run.id);
  history.refresh(run.id);
  redrawAll();
  linkRecording(run);
}

/**
 * The recording is linked once the run has ended and its file is complete. Its worker may still be writing it
 * (longer when it also streams to a viewer), so the run is asked again for a while, less often each time.
 */
function linkRecording(run, tries = 0) {
  api.run(run.id).then((done) => {
    if (state.run !== run) return;
    showDownloads(run.id, done.links);
    if (!done.links?.recording && tries < 8) setTimeout(() => linkRecording(run, tries + 1), Math.min(250 * 2 ** tries, 2000));
  }).catch(() => {});
}

async function pauseOrResume() {
  if (!state.run || state.run.status === 'queued') return; // (Space too) it pauses once it has started
  try {
    if (state.phase === 'running') {
      await api.pause(state.run.id);
      setPhase('paused');
    } else if (state.phase === 'paused') {
      await api.resume(state.run.id);
      setPhase('running');
    }
  } catch (err) {
    showApiError(err, null);
  }
}

async function stop() {
  if (!state.run || !live()) return;
  try {
    await api.stop(state.run.id);
  } catch (err) {
    showApiError(err, null);
  }
}

async function restart() {
  if (live()) {
    const id = state.run.id;
    await stop();
    // The new run starts once the old one has ended (its end frame sets the phase).
    const deadline = Date.now() + 5000;
    while (live() && state.run?.id === id && Date.now() < deadline) await new Promise((r) => setTimeout(r, 50));
    if (live()) setPhase('finished');
  }
  await start();
}

function setPhase(phase) {
  state.phase = phase;
  document.body.dataset.phase = phase;
  const running = phase === 'running' || phase === 'paused' || phase === 'starting';
  $('btn-start').disabled = running;
  $('btn-pause').disabled = !(phase === 'running' || phase === 'paused');
  $('btn-pause').innerHTML = phase === 'paused'
    ? '<span aria-hidden="true">▶</span> Resume <kbd>Space</kbd>' : '<span aria-hidden="true">❚❚</span> Pause <kbd>Space</kbd>';
  $('btn-stop').disabled = !(phase === 'running' || phase === 'paused');
  $('btn-restart').disabled = phase === 'starting' || !state.run;
  controls.setRunning(running);
  lessons.relock();
  statusLine();
}

function statusLine() {
  const run = state.run;
  const box = $('run-status');
  const queued = live() && run?.status === 'queued';
  const status = queued ? 'queued' : ['starting', 'running', 'paused'].includes(state.phase) ? state.phase
    : run ? run.status : 'ready';
  box.dataset.status = status;
  $('btn-pause').disabled = queued || !live(); // a run that has not started cannot pause yet
  if (queued) {
    // never "running t = 0.00" for a run that waits: what it waits for, and how long so far
    const w = state.waiting;
    const secs = w ? w.seconds + (Date.now() - w.at) / 1000 : 0;
    box.querySelector('.text').textContent = w ? `${w.reason}: ${Math.floor(secs)} s` : 'queued';
    return;
  }
  const t = run ? ` t = ${run.tReached.toFixed(2)} / ${fmt(run.duration)} s` : '';
  box.querySelector('.text').textContent = `${status}${t}`;
}

// ---- drawing -----------------------------------------------------------------------------------------------------

function showRun(sc) {
  state.hidden = new Set();
  state.laneNotes = {};
  charts?.setHidden(state.hidden);
  const controllers = Object.fromEntries(Object.entries(sc.lanes).map(([lane, l]) => [lane, l.controller]));
  state.chartOptions = {
    controllers,
    uMax: sc.plant?.u_max ?? null,
    showTrue: sc.disturbance?.where === 'output' || (sc.measurement?.noise_std ?? 0) > 0,
  };
  const eta = sc.plant?.eta ?? 1 / 21;
  state.armOptions = { controllers, toLink: sc.plant?.output === 'motor' ? (q) => eta * q : (q) => q };
  arms.setLanes(Object.keys(sc.lanes), state.armOptions);
  for (const lane of LANES) controls.laneStatus(lane, '');
  charts?.setRuns([state.run, state.compare], state.chartOptions);
  $('downloads').hidden = true;
  redrawAll();
}

function redrawAll() {
  state.dirty = true;
}

function frame() {
  if (state.dirty) {
    state.dirty = false;
    charts?.update();
    if (state.run) {
      if (!state.run.finished || state.cursorIdx === null) arms.show(state.run);
      metrics.show([state.run, state.compare], state.hidden);
      analysis.setRun(state.run);
      $('metrics-sub').hidden = state.run.finished;
      renderEvents(state.run);
      statusLine();
      if (!state.run.finished) laneStatuses(state.run);
    }
  }
  requestAnimationFrame(frame);
}

function renderEvents(run) {
  const list = $('event-list');
  if (list.childElementCount === run.events.length && list.dataset.run === run.id) return;
  list.dataset.run = run.id;
  list.replaceChildren(...run.events.map((ev, i) => {
    const li = document.createElement('li');
    const num = document.createElement('span');
    num.className = 'num';
    num.textContent = String(i + 1);
    li.append(num, ` t = ${ev.t.toFixed(3)} s: ${eventLabel(ev.overrides)}`);
    return li;
  }));
}

function laneStatuses(run) {
  for (const lane of LANES) {
    const st = run?.laneStatus?.[lane];
    const note = live() ? state.laneNotes[lane] : '';
    if (st?.status === 'diverged') {
      const others = run.lanes.filter((l) => l !== lane && run.laneStatus?.[l]?.status !== 'diverged');
      const going = others.length && !run.finished ? ` ${others.map((l) => LANE_TITLES[l] ?? l).join(' and ')} carr${others.length > 1 ? 'y' : 'ies'} on.` : '';
      controls.laneStatus(lane, `${LANE_TITLES[lane] ?? lane} diverged at t = ${fmt(st.diverged_at, 3)} s: its state went non-finite. `
        + `Lower the gains or the bandwidth.${going}${note ? ` ${note}` : ''}`, true);
    } else {
      controls.laneStatus(lane, note ?? '');
    }
  }
}

function showDownloads(id, links = state.links) {
  const box = $('downloads');
  box.hidden = false;
  // A recording and a viewer are offered when the server links them (GET /api/runs/{id} -> links).
  const rrd = links?.recording;
  const safe = (href) => new URL(href, document.baseURI).href;
  box.innerHTML = `<span>Download this run:</span>
    <a class="button" href="${api.signalsUrl(id, 'csv')}" download="${id}.csv" data-act="csv">CSV</a>
    <a class="button" href="${api.signalsUrl(id, 'parquet')}" download="${id}.parquet" data-act="parquet">Parquet</a>
    ${rrd ? `<a class="button" href="${safe(rrd)}" download="${id}.rrd" data-act="rrd" title="The run as a Rerun recording">Rerun .rrd</a>` : ''}`;
  // With the bundled viewer, "Open in Rerun" opens this recording: the viewer's page names it in its url
  // parameter and fetches it from here (the server lets that viewer's origin read recordings).
  if (rrd && state.viewerWeb) {
    const url = new URL(state.viewerWeb);
    url.searchParams.set('url', safe(rrd));
    showViewer(url.href, "This run's recording in the Rerun viewer");
  }
}

/** ``href`` as an absolute http(s) URL, or null (only a page a browser can open gets a button). */
function webUrl(href) {
  let url = null;
  try { url = href ? new URL(href, document.baseURI) : null; } catch { url = null; }
  return url && ['http:', 'https:'].includes(url.protocol) ? url.href : null;
}

/**
 * "Open in Rerun": the web viewer that `pm1r serve --rerun` runs beside the server, which shows the live runs
 * as they stream to it, or (``showDownloads``) a finished run's recording.
 */
function showViewer(href, title = 'The Rerun viewer this server runs: live runs stream to it as they go') {
  state.viewer = webUrl(href);
  const link = $('btn-rerun');
  link.hidden = !state.viewer;
  link.title = title;
  if (state.viewer) link.href = state.viewer;
  else link.removeAttribute('href');
}

// ---- history -----------------------------------------------------------------------------------------------------

async function loadFinished(id) {
  const run = await api.run(id);
  const every = Math.max(1, Math.ceil(run.duration / (run.scenario?.ts ?? 0.001) / TARGET_POINTS));
  const table = await api.signals(id, { every });
  return { run, data: RunData.fromSignals(run, table) };
}

async function openRun(id) {
  if (live()) {
    showRunError('A run is going: stop it before opening another one.', true);
    return;
  }
  try {
    const { run, data } = await loadFinished(id);
    state.stream?.close();
    state.run = data;
    state.compare = null;
    showRun(run.scenario);
    setPhase('finished');
    laneStatuses(data);
    showDownloads(id, run.links);
    $('viewing').hidden = false;
    $('viewing').textContent = `Viewing run ${run.name} (${id.slice(0, 6)}), ${run.status}, from ${new Date(run.created).toLocaleString()}.`;
    history.mark(id, null);
    hideRunError();
  } catch (err) {
    apiFailed(err);
  }
}

async function overlayRun(id) {
  if (!state.run || live()) {
    showRunError(state.run ? 'Overlay works on finished runs: stop the live run first.' : 'Open a run first, then overlay another.', true);
    return;
  }
  if (id === state.run.id) return;
  try {
    const { data } = await loadFinished(id);
    state.compare = data;
    charts?.setRuns([state.run, state.compare], state.chartOptions);
    $('viewing').hidden = false;
    $('viewing').textContent = `Comparing A = ${state.run.id.slice(0, 6)} (solid) with B = ${id.slice(0, 6)} (dashed).`;
    history.mark(state.run.id, id);
    redrawAll();
  } catch (err) {
    apiFailed(err);
  }
}

// ---- errors and banners ------------------------------------------------------------------------------------------

/** An API error in words, next to the control it names (or the one that caused it), else under the run controls. */
function showApiError(err, fallbackPath) {
  if (err instanceof NetworkError) {
    apiFailed(err);
    return;
  }
  if (err instanceof ApiError && err.status === 401) {
    if (askToken(err.detail)) showRunError('Token saved: try again.', true);
    else showRunError(err.detail);
    return;
  }
  const detail = err instanceof ApiError ? err.detail : String(err.message ?? err);
  const field = errorField(detail);
  if (controls.showError(field ?? fallbackPath, detail)) return;
  showRunError(detail);
}

function apiFailed(err) {
  if (err instanceof NetworkError) {
    showBanner(`The server does not answer. Is pm1r serve running? Retrying…`);
    waitForServer();
  } else {
    showRunError(err instanceof ApiError ? err.detail : String(err.message ?? err));
  }
}

let serverWait = null;
function waitForServer() {
  if (serverWait) return;
  serverWait = setInterval(async () => {
    try {
      await api.health();
      clearInterval(serverWait);
      serverWait = null;
      hideBanner();
      if (!state.base) load();
      else history.refresh();
    } catch { /* still down */ }
  }, 2000);
}

function showBanner(text) {
  $('banner').textContent = text;
  $('banner').hidden = false;
}

function hideBanner() {
  $('banner').hidden = true;
}

function showRunError(text, soft = false) {
  const p = $('run-error');
  p.textContent = text;
  p.hidden = false;
  p.classList.toggle('soft', soft);
}

function hideRunError() {
  $('run-error').hidden = true;
}

/** Ask for the server's API token; true when one was given (kept for this browser tab only). */
function askToken(detail) {
  const value = window.prompt(`${detail}\n\nThis server needs its API token (PM1R_API_TOKEN):`);
  if (!value || !value.trim()) return false;
  setToken(value.trim());
  return true;
}

// ---- buttons and keys --------------------------------------------------------------------------------------------

function wireButtons() {
  $('btn-start').addEventListener('click', () => start());
  $('btn-pause').addEventListener('click', pauseOrResume);
  $('btn-stop').addEventListener('click', stop);
  $('btn-restart').addEventListener('click', restart);
  $('btn-history').addEventListener('click', () => history.refresh());
  $('btn-big').addEventListener('click', () => setBig(!document.documentElement.classList.contains('big')));
  $('btn-learn').addEventListener('click', toggleLearn);
  $('btn-share').addEventListener('click', share);
  $('btn-png').addEventListener('click', downloadPng);
  $('preset').addEventListener('change', async (e) => {
    try { await loadPreset(e.target.value); } catch (err) { showApiError(err, 'preset'); }
  });
  $('pace').addEventListener('change', (e) => {
    state.pace = e.target.value;
    updateShare();
    if (live()) queuePatch({ realtime_factor: paceValue() });
  });
  $('window-s').addEventListener('change', (e) => {
    if (!charts) return;
    charts.window = Math.max(0.5, Number(e.target.value) || 10);
    redrawAll();
  });
  $('follow').addEventListener('change', (e) => {
    if (!charts) return;
    charts.follow = e.target.checked;
    if (e.target.checked) charts.userZoom = false;
    redrawAll();
  });
}

function wireKeys() {
  document.addEventListener('keydown', (e) => {
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    const t = e.target;
    const typing = t instanceof HTMLElement && (t.isContentEditable || t.tagName === 'TEXTAREA' || t.tagName === 'SELECT'
      || (t.tagName === 'INPUT' && !['range', 'checkbox'].includes(t.type)));
    if (e.key === 'Escape' && live()) { e.preventDefault(); stop(); return; }
    if (typing) return;
    if (e.key === ' ' && !(t instanceof HTMLButtonElement) && !(t instanceof HTMLInputElement)) {
      e.preventDefault();
      if (live()) pauseOrResume(); else start();
    } else if (e.key === 'r' || e.key === 'R') {
      if (state.run) restart();
    } else if (e.key === 'd' || e.key === 'D') {
      const sw = $('dist-switch');
      if (sw.disabled) return; // locked by a lesson
      sw.checked = !sw.checked;
      sw.dispatchEvent(new Event('change'));
    } else if (e.key === 'l' || e.key === 'L') {
      setBig(!document.documentElement.classList.contains('big'));
    } else if (e.key === '?') {
      const dlg = $('shortcuts');
      if (dlg.open) dlg.close(); else dlg.showModal();
    }
  });
}

function setBig(on) {
  document.documentElement.classList.toggle('big', on);
  $('btn-big').setAttribute('aria-pressed', String(on));
  localStorage.setItem('pm1r-big', on ? '1' : '0');
  setTimeout(() => charts?.rebuild(), 0);
}

function toggleLearn() {
  const learn = $('learn');
  learn.hidden = !learn.hidden;
  $('btn-learn').setAttribute('aria-expanded', String(!learn.hidden));
  if (!learn.hidden) learn.scrollIntoView({ behavior: 'smooth', block: 'start' });
}

async function share() {
  updateShare();
  const box = $('share-box');
  box.hidden = false;
  const input = $('share-url');
  input.value = location.href;
  input.select();
  try {
    await navigator.clipboard.writeText(location.href);
    $('share-note').textContent = 'Copied. Anyone opening it gets this preset with these settings.';
  } catch {
    $('share-note').textContent = 'Copy this link: it reproduces the preset with these settings.';
  }
}

async function downloadPng() {
  const blob = await charts?.png();
  if (!blob) return;
  const a = document.createElement('a');
  a.href = URL.createObjectURL(blob);
  a.download = `pm1r-${state.run?.id ?? 'charts'}.png`;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}

window.addEventListener('hashchange', async () => {
  if (live() || !state.presets.length || lessons.lesson) return; // a lesson keeps its own scenario
  const shared = decodeShare(location.hash);
  const current = encodeShare({ preset: state.presetName, overrides: diffOverrides(state.base, state.scenario), pace: state.pace });
  if (location.hash.replace(/^#/, '') === current) return;
  if (shared.pace) { state.pace = String(shared.pace); $('pace').value = state.pace; }
  try { await loadPreset(shared.preset ?? state.presetName, shared.overrides); } catch (err) { showApiError(err, 'preset'); }
});

expose('pm1r', {
  phase: () => state.phase, run: () => state.run, compare: () => state.compare, presetName: () => state.presetName,
  base: () => state.base, scenario: () => state.scenario, dirty: () => state.dirty,
  lesson: () => lessons.lesson ?? null,
}, { plots: () => (charts ? charts.plots.map((p) => p.plot) : []), analysis, getPath });

requestAnimationFrame(frame);
boot();

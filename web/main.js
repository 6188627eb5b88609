// The dashboard's composition root: it makes the store, the session (runs), the editor (the scenario) and the
// router (the address), shows the screen of the address (screens.js: the dashboard's views, dashboard.js), loads
// the presets, and paints what changed once an animation frame. The parts do the work; this file only joins them.

import * as analysisView from './analysis.js';
import { api, ApiError, onTokenRefused, setSolo, token } from './api.js';
import { forgetCredential, loadCredential, takeTeacherLink } from './classroom.js';
import { mountDashboard } from './dashboard.js';
import { byId as $, listen } from './dom.js';
import { EVENTS } from './events.js';
import { DRAWN } from './frames.js';
import { Editor } from './editor.js';
import { renderLearn } from './learn.js';
import * as lessonsView from './lessons.js';
import { explain } from './refusals.js';
import { parseRoute, Router, screenOf } from './router.js';
import { Screens } from './screens.js';
import { getPath } from './scenario.js';
import { Session } from './session.js';
import { RunStream, streamUrl } from './socket.js';
import { Store } from './store.js';
import { expose } from './testapi.js';
import * as consoleView from './views/console.js';
import { webUrl } from './views/results.js';
import { paceOf } from './views/scenario.js';

// the teacher's link (#teacher=<token>) is kept as the teacher's credential and taken out of the address at once,
// before the router or anything else reads it
takeTeacherLink();

const store = new Store();
// with a token, each connection takes a one-time ticket (POST /api/stream-tickets): the token never goes in a URL
// once the charts are there, the stream sends what they can show (min and max per pixel column) instead of `every`
// (and of the signals, those the charts, the arms and the Analysis panel read: e_true is in the downloads; q, drawn
// only beside a noisy y, is how far the arm went, which says whether the linear view describes the run)
const streamView = (every) => {
  const view = chartsReady?.viewParams() ?? null;
  if (chartsReady) chartsReady.viewAsked = view;
  const drawn = DRAWN.filter((s) => s !== 'e_true');
  return view ? { ...view, signals: drawn.join(',') } : { every, signals: DRAWN.join(',') };
};
const stream = (id, every, handlers) => new RunStream(async () => streamUrl(document.baseURI, id,
  { history: 'true', ...streamView(every), ticket: token() ? (await api.streamTicket()).ticket : null }), handlers);
const session = new Session(store, { api, stream });
const editor = new Editor(store, session, { api });
const router = new Router({ onRoute: (route) => routed(route) });
/** A class's push, taken by a student's next Start: its lesson, or its preset with its overrides. */
async function applyPush(push) {
  if (push.lesson) { await lessons.start(push.lesson); return; }
  if (store.state.lesson) lessons.leave();
  await editor.loadPreset(push.preset ?? 'demo', push.overrides ?? {});
}
/** A request failed: said at the control `path` names when `atControl`, else under the run controls. */
const failed = (error, path = null, atControl = false) => store.emit(EVENTS.problem, { error, path, atControl });

// the screens of the address (#/live, #/analysis and #/lessons/ID are the dashboard's; #/sweeps is another page):
// showing one destroys the views of the one before
const screens = new Screens({
  dashboard: () => mountDashboard(document, store, { api, session, editor, router, failed,
    onBack: () => (store.state.base ? runList.refresh() : enter()), onSignedIn: () => enter(), applyPush,
    toggleBig: () => setBig(!document.documentElement.classList.contains('big')),
    onView: () => session.stream?.reopen?.() }),
});
const { scenario, classroom, share, history: runList, charts } = screens.show('dashboard').views;
// a class's push is taken by a student's next Start (Restart starts through it too)
const startRun = session.start.bind(session);
session.start = async () => { if (!store.live && store.state.phase !== 'starting') await classroom.beforeStart(); return startRun(); };
// the teacher's console (#/class) and the projector (#/spotlight), in the dashboard's place when routed to
const classPages = consoleView.mount(document, store, { api, shareHash: () => share.current() });
// a lesson's control chip points at a control: its panel comes forward (captured: before the chip's own handler
// scrolls to the control and focuses it)
listen(document, 'click', (e) => {
  const chip = e.target instanceof Element ? e.target.closest('.lesson-chip.control') : null;
  if (chip) store.emit(EVENTS.reveal, { node: scenario.fieldOf(chip.dataset.path) });
}, true);

const analysis = analysisView.mount($('analysis'), store);
const lessons = lessonsView.mount($('lesson'), store, { button: $('btn-lessons'), api, editor, onError: failed });

store.on(EVENTS.preset, (_, s) => renderLearn($('learn'), s.presetName));
listen($('btn-big'), 'click', () => setBig(!document.documentElement.classList.contains('big')));
listen($('btn-learn'), 'click', () => {
  const learn = $('learn');
  learn.hidden = !learn.hidden;
  $('btn-learn').setAttribute('aria-expanded', String(!learn.hidden));
  if (!learn.hidden) learn.scrollIntoView({ behavior: 'smooth', block: 'start' });
});

function setBig(on) {
  document.documentElement.classList.toggle('big', on);
  $('btn-big').setAttribute('aria-pressed', String(on));
  localStorage.setItem('pm1r-big', on ? '1' : '0');
  store.emit(EVENTS.largeFont, { on });
}

/**
 * Who this browser is (GET /api/me), then the page. Solo mode: the dashboard as it always was. Class mode: the
 * join screen until this browser holds a credential the server takes, then the dashboard with the name on top.
 */
async function enter() {
  const held = loadCredential();
  let me;
  try {
    me = await api.me();
  } catch (err) {
    if (err instanceof ApiError && err.status === 401) return; // the token was refused: the join screen says so
    if (err instanceof ApiError && err.status === 429) { // the back-off: said, with when, and tried again then
      const wait = err.retryAfter ?? 10;
      store.emit(EVENTS.notice, { text: `${explain(err, { role: held?.role }).text} The page tries again by itself then.` });
      setTimeout(enter, wait * 1000);
      document.body.dataset.ready = '1';
      return;
    }
    if (!(err instanceof ApiError && err.status === 404)) {
      failed(err); // (the server does not answer: the banner says so, and this is done again once it does)
      document.body.dataset.ready = '1';
      return;
    }
    me = { mode: 'solo', role: 'solo', student: null, class: null }; // a server from before classes
  }
  setSolo(me.mode !== 'class');
  store.update(EVENTS.me, { me });
  if (me.mode === 'class' && me.role !== 'teacher' && me.role !== 'student') {
    if (held) forgetCredential(); // kept, but the server does not know it (any more)
    classroom.showJoin(held ? explain({ status: 401 }, { role: held.role, fresh: classroom.fresh }).text : null);
    document.body.dataset.ready = '1';
    return;
  }
  classroom.showDashboard(me);
  classPages.route(parseRoute(location.hash)); // #/class and #/spotlight: the console or the projector instead
  await load();
}

// a token the server no longer takes (a student removed, a class restarted): forgotten, and the join screen says why
onTokenRefused((error) => {
  const held = loadCredential();
  if (!held) return; // (said already: several requests may come back 401 together)
  forgetCredential();
  session.stream?.close();
  store.update(EVENTS.me, { me: { ...store.state.me, role: 'anonymous', student: null } });
  classroom.showJoin(explain(error, { role: held.role, fresh: classroom.fresh }).text);
});

/** Presets, limits and the shared setup from the server; again once it answers, if it did not at first. */
async function load() {
  try {
    const [presets, health] = await Promise.all([api.presets(), api.health()]);
    store.update(EVENTS.presets, { presets, limits: health.limits ?? store.state.limits,
      viewerWeb: webUrl(health.viewer ?? health.rerun?.web) });
    store.emit(EVENTS.viewer, { href: health.rerun?.viewer });
    const route = parseRoute(location.hash);
    const fallback = presets.find((p) => p.default)?.name ?? presets[0]?.name;
    const name = presets.some((p) => p.name === route.share.preset) ? route.share.preset : fallback;
    store.update(EVENTS.pace, { pace: paceOf(route.share.pace ?? store.state.pace) });
    const lessonId = lessonsView.lessonFromUrl(location.href) ?? (route.view === 'lessons' ? route.id : null);
    if (!(lessonId && await lessons.start(lessonId))) await editor.loadPreset(name, route.share.overrides);
    if (route.view === 'analysis') $('analysis').scrollIntoView({ block: 'start' });
    store.emit(EVENTS.banner, { text: null });
  } catch (err) {
    failed(err);
  }
  runList.refresh();
  document.body.dataset.ready = '1';
}

/** The user changed the address: another view, a lesson, or a shared setup (not while a run goes or in a lesson). */
async function routed(route) {
  if (takeTeacherLink()) { location.reload(); return; } // a teacher link pasted into an open page
  if (classPages.route(route)) return; // the console or the projector; any other view gives the dashboard back
  const screen = screenOf(route);
  if (screen === null) { location.assign('sweep.html'); return; } // (the page goes, and its views with it)
  screens.show(screen); // (another screen's views destroyed first)
  if (route.view === 'analysis') { $('analysis').scrollIntoView({ block: 'start' }); return; }
  if (route.view === 'lessons' && route.id) { await lessons.start(route.id); return; }
  const s = store.state;
  if (store.live || !s.presets.length || s.lesson) return; // a lesson keeps its own scenario
  if (location.hash === share.current()) return;
  if (route.share.pace) store.update(EVENTS.pace, { pace: paceOf(route.share.pace) });
  try {
    await editor.loadPreset(route.share.preset ?? s.presetName, route.share.overrides);
  } catch (err) {
    failed(err, 'preset', true);
  }
}

/** Draw what changed since the last frame: the charts, the arms, the tables, the status line. */
function paint() {
  if (store.state.dirty) {
    store.update(EVENTS.paint, { dirty: false });
  }
  requestAnimationFrame(paint);
}

expose('pm1r', {
  phase: () => store.state.phase, run: () => store.state.run, compare: () => store.state.compare,
  presetName: () => store.state.presetName, base: () => store.state.base, scenario: () => store.state.scenario,
  dirty: () => store.state.dirty, lesson: () => store.state.lesson,
}, { plots: () => chartsPlots(), analysis: analysis.panel, getPath });

let chartsReady = null;
charts.then((view) => { chartsReady = view.charts; });
const chartsPlots = () => (chartsReady ? chartsReady.plots.map((p) => p.plot) : []);

if (localStorage.getItem('pm1r-big') === '1') setBig(true);
renderLearn($('learn'));
router.start();
requestAnimationFrame(paint);
enter();

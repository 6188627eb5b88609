// Lessons: guided, checked exercises (GET /api/lessons), as a view. A lesson loads its scenario into the controls,
// locks every control but the ones it lets the student move (the store's `lessonControls`, which the editor
// enforces; the controls are also shown greyed), shows its steps beside the charts with the one the student is on,
// and checks its goal on the run as it goes (POST /api/lessons/{id}/check: the values so far, the verdict once the
// run has ended, and the step shown). Progress (opened, passed, step, hints shown) is kept in this browser's
// localStorage; a student of a class also has it on the server (GET /api/me/progress), merged in: passed wins, the
// furthest step wins. A link opens a lesson: ?lesson=ID.

import { EVENTS } from './events.js';
import { announcer } from './announce.js';
import { el, listen } from './dom.js';
import { allowed } from './editor.js';
import { fmt } from './plot.js';
import { pageAddress } from './router.js';
import { diffOverrides } from './scenario.js';

export { allowed };

const STORE_KEY = 'pm1r-lessons';
const CHECK_MS = 1000; // how often a running run is checked against the goal
const CHART_NAMES = { output: 'the output chart', voltage: 'the voltage chart', error: 'the error chart',
  disturbance: 'the disturbance chart', metrics: 'the metrics table', arm: 'the arm',
  analysis: 'the Analysis panel' };
const CHART_TARGET = { output: '#charts .chart-output', voltage: '#charts .chart-voltage', error: '#charts .chart-error',
  disturbance: '#charts .chart-disturbance', metrics: '.metrics-card', arm: '.arms-card',
  analysis: '#analysis' };

/** Progress per lesson id: {passed, hints, opened, step}; in localStorage, so it survives a reload. */
export function loadProgress(storage = globalThis.localStorage) {
  try {
    const data = JSON.parse(storage?.getItem(STORE_KEY) ?? '{}');
    return data && typeof data === 'object' && !Array.isArray(data) ? data : {};
  } catch {
    return {};
  }
}

export function saveProgress(progress, storage = globalThis.localStorage) {
  try {
    storage?.setItem(STORE_KEY, JSON.stringify(progress));
  } catch { /* storage refused (private mode): the progress lasts as long as the page */ }
}

/**
 * This browser's progress (`local`, as loadProgress gives it) with the server's (`server`: GET /api/me/progress's
 * list of {lesson, step, passed, passed_at, ...}): a lesson the server knows is opened, passed when either says so,
 * at the furthest step either reached; hints and the solution shown stay this browser's. Returns a new object.
 */
export function mergeProgress(local, server) {
  if (!Array.isArray(server)) throw new TypeError(`mergeProgress: the server's progress must be a list, not ${typeof server}`);
  const merged = { ...local };
  for (const row of server) {
    if (!row || typeof row.lesson !== 'string') continue;
    const mine = merged[row.lesson] ?? {};
    const step = Math.max(Number.isInteger(mine.step) ? mine.step : 0, Number.isInteger(row.step) ? row.step : 0);
    merged[row.lesson] = { ...mine, opened: true, passed: Boolean(mine.passed || row.passed), step,
      ...(row.passed_at ? { passedAt: row.passed_at } : {}) };
  }
  return merged;
}

/** The lesson id of a page address (?lesson=ID), or null. */
export function lessonFromUrl(href) {
  const id = new URL(href).searchParams.get('lesson');
  return id && /^[a-z0-9][a-z0-9-]{0,63}$/.test(id) ? id : null;
}

function valueText(value, unit) {
  if (typeof value === 'number') return `${fmt(value)}${unit && unit !== '1' ? ` ${unit}` : ''}`;
  return value === null || value === undefined ? '–' : String(value);
}

/** The step shown of a lesson with `count` steps, from its progress: 0 (the first) up to the last. */
const stepOf = (progress, count) => Math.min(Math.max(Number.isInteger(progress?.step) ? progress.step : 0, 0), count - 1);

/**
 * The Lessons panel as a view. `root`: the panel (#lesson); `button`: what opens it (#btn-lessons); `api`: api.js's
 * api (lessons, lesson, preset, checkLesson, myProgress); `editor`: the Editor (loads a lesson's scenario, refuses
 * what the lesson locks); `onError(err)`; `storage`: where the progress is kept; `timers`: {setInterval,
 * clearInterval}. Returns `{ start(id), leave(), showList(), destroy() }`; destroy() removes every listener, the
 * interval and the live region it made, and frees the controls.
 */
export function mount(root, store, { button, api, editor, onError, storage = globalThis.localStorage,
  timers = globalThis }) {
  let checking = false;
  let finalFor = null; // the run whose final verdict is shown
  let lockedNodes = [];
  // the goal in words for screen readers, outside the panel that is rebuilt: said on change, every few seconds
  const region = el('p', { className: 'sr', id: 'lesson-said', role: 'status' });
  root.after(region);
  const said = announcer(region);
  const s = () => store.state;
  const classProgress = () => s().me?.mode === 'class' && s().me?.role === 'student';

  const isOpen = () => !root.hidden;
  function show(on) {
    root.hidden = !on;
    button.setAttribute('aria-expanded', String(on));
  }

  // ---- progress -----------------------------------------------------------------------------------------------

  function touch(id, fields) {
    const progress = { ...loadProgress(storage) };
    const kept = s().lessonProgress[id] ?? {};
    // (the store's is this browser's merged with the server's: a pass or a step reached there stays)
    progress[id] = { ...(progress[id] ?? {}), ...kept, ...fields };
    saveProgress(progress, storage);
    store.update(EVENTS.lessonProgress, { lessonProgress: { ...s().lessonProgress, [id]: progress[id] } });
  }

  /** This browser's progress, and in class mode the student's from the server, into the store. */
  async function refreshProgress() {
    let progress = loadProgress(storage);
    if (classProgress()) {
      try {
        progress = mergeProgress(progress, await api.myProgress());
      } catch (err) {
        onError(err);
      }
    }
    store.update(EVENTS.lessonProgress, { lessonProgress: progress });
  }

  // ---- the list -----------------------------------------------------------------------------------------------

  async function showList() {
    show(true);
    try {
      const [data] = await Promise.all([api.lessons(), refreshProgress()]);
      store.update(EVENTS.lessons, { lessons: { items: data.items, refused: data.refused ?? [] } });
    } catch (err) {
      onError(err);
      return;
    }
    render();
  }

  function renderList() {
    const { items, refused } = s().lessons ?? { items: [], refused: [] };
    const progress = s().lessonProgress;
    const passed = items.filter((item) => progress[item.id]?.passed).length;
    const rows = items.map((item) => {
      const p = progress[item.id] ?? {};
      const mark = p.passed ? el('span', { className: 'lesson-mark passed', title: 'passed', text: '✓ passed' })
        : p.opened ? el('span', { className: 'lesson-mark started', text: 'started' }) : null;
      return el('li', { 'data-lesson': item.id }, [
        el('button', { type: 'button', className: 'lesson-open', 'data-id': item.id, 'data-action': 'open' }, [
          el('strong', { text: item.title }), mark, el('span', { className: 'help', text: item.teaches })])]);
    });
    return [
      el('div', { className: 'card-head' }, [el('h2', { id: 'lesson-h', tabindex: -1, text: 'Lessons' }),
        el('button', { type: 'button', className: 'lesson-close', 'aria-label': 'Close the lessons', 'data-action': 'close',
          text: '×' })]),
      el('p', { className: 'help' }, ['Guided exercises with a goal that the run is checked against. Passed: ',
        el('span', { id: 'lessons-passed', text: String(passed) }), ` of ${items.length}.`]),
      el('ol', { className: 'lesson-list' }, rows),
      refused.length ? el('details', { className: 'lesson-refused' }, [el('summary', { text: 'Lesson files not loaded' }),
        el('ul', {}, refused.map((r) => el('li', { text: r.error })))]) : null,
    ];
  }

  // ---- a lesson -----------------------------------------------------------------------------------------------

  /** Open the lesson `id`: its scenario in the controls, everything else locked, its steps shown. */
  async function start(id) {
    let lesson;
    let base;
    try {
      [lesson, base] = await api.lesson(id).then(async (l) => [l, await api.preset(l.preset)]);
    } catch (err) {
      onError(err);
      return false;
    }
    unlock();
    delete document.body.dataset.lesson;
    finalFor = null;
    store.update(EVENTS.lesson, { lesson: null, lessonControls: null, lessonResult: null });
    try {
      await refreshProgress();
      await editor.loadPreset(lesson.preset, diffOverrides(base, lesson.scenario));
    } catch (err) {
      onError(err);
      return false;
    }
    touch(id, { opened: true });
    store.update(EVENTS.lesson, { lesson, lessonControls: lesson.controls, lessonResult: null });
    pageAddress().set({ params: { lesson: id } });
    show(true);
    document.body.dataset.lesson = id;
    render();
    lock();
    return true;
  }

  /** Back to the list, the lesson closed: every control free again; the scenario stays as it is. */
  function close() {
    unlock();
    store.update(EVENTS.lesson, { lesson: null, lessonControls: null, lessonResult: null });
    delete document.body.dataset.lesson;
  }

  /** Leave the lesson (and its address). */
  function leave() {
    close();
    pageAddress().set({ params: { lesson: null } });
    showList();
  }

  function controlLabel(path) {
    const row = document.querySelector(`.field[data-path="${CSS.escape(path)}"]`);
    const label = row?.querySelector('label')?.textContent?.trim() ?? path;
    const lane = path.startsWith('lanes.') ? ` (${path.split('.')[1].toUpperCase()})` : '';
    return `${label}${lane}`;
  }

  function renderLesson() {
    const l = s().lesson;
    const p = s().lessonProgress[l.id] ?? {};
    const hints = Math.min(p.hints ?? 0, l.hints.length);
    const step = stepOf(p, l.steps.length);
    const steps = l.steps.map((st, i) => el('li', { 'aria-current': i === step ? 'step' : null }, [st.text,
      st.chart ? ' ' : null,
      st.chart ? el('button', { type: 'button', className: 'lesson-chip', 'data-chart': st.chart, 'data-action': 'chart',
        text: `look at ${CHART_NAMES[st.chart] ?? st.chart}` }) : null,
      st.equation ? el('span', { className: 'eq', text: `eq. ${st.equation}` }) : null]));
    const controls = l.controls.map((c) => el('li', {}, [el('button', { type: 'button', className: 'lesson-chip control',
      'data-path': c, 'data-action': 'control', text: controlLabel(c) })]));
    const span = l.goal.t0 !== null || l.goal.t1 !== null
      ? ` over ${fmt(l.goal.t0 ?? 0)} s ≤ t < ${fmt(l.goal.t1 ?? l.scenario.duration)} s` : ' over the whole run';
    const solution = p.solution ? el('p', { className: 'lesson-solution' }, ['Solution: ',
      ...Object.entries(l.solution).flatMap(([k, v], i) => [i ? ', ' : null, `${controlLabel(k)} = `,
        el('code', { text: JSON.stringify(v) })]),
      l.solution_at !== null ? `, set while the run goes at t = ${fmt(l.solution_at)} s` : null]) : null;
    const more = hints < l.hints.length
      ? el('button', { type: 'button', className: 'lesson-hint', 'data-action': 'hint',
        text: `Show a hint (${hints + 1} of ${l.hints.length})` })
      : p.solution ? null : el('button', { type: 'button', className: 'lesson-show-solution', 'data-action': 'solution',
        text: 'Show the solution' });
    return [
      el('div', { className: 'card-head' }, [el('h2', { id: 'lesson-h', tabindex: -1, text: l.title }),
        el('button', { type: 'button', className: 'lesson-back', title: 'Back to the list of lessons', 'data-action': 'back',
          text: 'All lessons' })]),
      el('p', { className: 'lesson-teaches', text: l.teaches }),
      el('ol', { className: 'lesson-steps' }, steps),
      el('p', { className: 'lesson-step-nav' }, [el('span', { className: 'help', id: 'lesson-step',
        text: `Step ${step + 1} of ${l.steps.length}` }), step < l.steps.length - 1 ? ' ' : null,
      step < l.steps.length - 1 ? el('button', { type: 'button', className: 'lesson-next', 'data-action': 'next',
        text: 'Next step' }) : null]),
      el('div', { className: 'lesson-controls' }, [el('span', { text: 'You may move:' }), el('ul', {}, controls),
        el('span', { className: 'help', text: 'The other controls are locked for this lesson.' })]),
      el('section', { className: 'lesson-goal' }, [el('h3', {}, ['Goal', el('span', { className: 'help', text: span })]),
        el('div', { id: 'lesson-goal' })]),
      el('div', { className: 'lesson-hints' }, [el('ol', {}, l.hints.slice(0, hints).map((h) => el('li', { text: h }))),
        more, solution]),
      el('p', { className: 'lesson-closing', hidden: true }),
      el('p', {}, [el('button', { type: 'button', className: 'lesson-leave', 'data-action': 'leave',
        text: 'Leave the lesson' })]),
    ];
  }

  /** The panel rebuilt from the store: the list, or the lesson open; the focus kept where it was. */
  function render() {
    const refocus = focusKeeper(root);
    root.replaceChildren(...(s().lesson ? renderLesson() : renderList()).filter(Boolean));
    if (s().lesson) renderGoal();
    refocus();
  }

  /** The goal: each condition with its value so far and its target, and the verdict. */
  function renderGoal() {
    const box = root.querySelector('#lesson-goal');
    const lesson = s().lesson;
    if (!box || !lesson) return;
    const r = s().lessonResult && s().lessonResult.run === s().run?.id ? s().lessonResult : null;
    const rows = lesson.goal.conditions.map((c, i) => {
      const got = r?.conditions?.[i];
      const state = !got ? 'pending' : got.met ? 'met' : 'unmet';
      const target = got && typeof got.target === 'number' ? valueText(got.target, c.unit) : String(got?.target ?? c.target);
      return el('tr', { className: state, 'data-condition': i }, [
        el('td', { className: 'cond' }, [el('code', { text: c.text })]),
        el('td', { className: 'value', text: got ? valueText(got.value, got.unit) : '–' }),
        el('td', { className: 'target', text: `${c.op} ${target}` }),
        el('td', { className: 'verdict', 'aria-label': state, text: state === 'met' ? '✓' : state === 'unmet' ? '✗' : '·' })]);
    });
    let status = 'Press Start: the goal is checked while the run goes.';
    let cls = 'waiting';
    if (r?.passed) { status = 'Passed! The run meets the goal.'; cls = 'passed'; }
    else if (r?.final) { status = `Not passed yet. ${r.message}.`; cls = 'failed'; }
    else if (r) { status = `Running: the values so far (t = ${fmt(r.t, 3)} s); the verdict comes when the run ends.`; cls = 'running'; }
    box.replaceChildren(el('p', { className: `lesson-status ${cls}`, id: 'lesson-status', text: status }),
      el('table', { className: 'lesson-conditions' }, [
        el('thead', {}, [el('tr', {}, [el('th', { scope: 'col', text: 'condition' }), el('th', { scope: 'col', text: 'value' }),
          el('th', { scope: 'col', text: 'target' }), el('th', { scope: 'col' }, [el('span', { className: 'sr', text: 'met' })])])]),
        el('tbody', {}, rows)]));
    const met = r?.conditions?.filter((c) => c.met).length ?? 0;
    const n = lesson.goal.conditions.length;
    said.say(r?.passed || r?.final || !r ? status
      : `Running: ${met} of ${n} condition${n === 1 ? '' : 's'} met so far; the verdict comes when the run ends.`);
    const closing = root.querySelector('.lesson-closing');
    closing.hidden = !r?.passed;
    closing.textContent = r?.passed ? lesson.closing : '';
  }

  /** Check the run on screen: while it goes, and once more when it has ended. */
  async function tick() {
    const lesson = s().lesson;
    if (!lesson || checking) return;
    const run = s().run;
    const phase = s().phase;
    if (!run?.id || !['running', 'paused', 'finished'].includes(phase)) return;
    if (phase === 'finished' && finalFor === run.id) return;
    checking = true;
    try {
      const step = stepOf(s().lessonProgress[lesson.id], lesson.steps.length);
      const result = await api.checkLesson(lesson.id, run.id, step);
      if (s().lesson !== lesson || s().run?.id !== run.id) return;
      if (result.final) finalFor = run.id;
      store.update(EVENTS.lessonResult, { lessonResult: result });
      if (result.passed && !s().lessonProgress[lesson.id]?.passed) touch(lesson.id, { passed: true });
      renderGoal();
    } catch (err) {
      // a run that has just started may not be known yet; any other error is shown once, then checked again
      if (err?.status !== 404) onError(err);
    } finally {
      checking = false;
    }
  }

  // ---- locking ------------------------------------------------------------------------------------------------

  /** Disable every control the lesson does not allow (shown, greyed, with a title saying why). */
  function lock() {
    const controls = s().lessonControls;
    if (!controls) return;
    const disable = (node, why = 'Locked by the lesson') => {
      if (!node || node.disabled) return;
      node.disabled = true;
      node.dataset.lessonLocked = '1';
      node.dataset.lessonTitle = node.title ?? '';
      node.title = why;
      lockedNodes.push(node);
    };
    for (const row of document.querySelectorAll('.sidebar .field[data-path], #lanes .field[data-path]')) {
      const path = row.dataset.path;
      if (path === 'pace') continue; // the pace is not part of the scenario
      const free = allowed(controls, path);
      row.classList.toggle('locked', !free);
      row.classList.toggle('lesson-control', free && path !== 'preset');
      if (!free) row.querySelectorAll('input, select, button').forEach((n) => disable(n));
    }
    for (const lane of document.querySelectorAll('.lane-card[data-path]')) {
      if (!allowed(controls, lane.dataset.path)) disable(lane.querySelector('.lane-toggle input'));
    }
    for (const section of ['reference', 'disturbance']) {
      if (allowed(controls, `${section}.extra`)) continue;
      document.querySelectorAll(`#${section}-fields .add-term, #${section}-fields .remove-term`).forEach((n) => disable(n));
    }
  }

  function unlock() {
    for (const node of lockedNodes) {
      if (node.dataset.lessonLocked !== '1') continue;
      node.disabled = false;
      node.title = node.dataset.lessonTitle ?? '';
      delete node.dataset.lessonLocked;
      delete node.dataset.lessonTitle;
    }
    lockedNodes = [];
    document.querySelectorAll('.field.locked, .field.lesson-control').forEach((row) => row.classList.remove('locked', 'lesson-control'));
  }

  /** Lock again after the page re-enabled a control (a run ended, terms rebuilt). */
  function relock() {
    if (!s().lessonControls) return;
    lockedNodes = lockedNodes.filter((n) => n.isConnected && n.disabled);
    lock();
  }

  // ---- what the panel's buttons do (one listener for them all) ------------------------------------------------

  function onClick(e) {
    const target = e.target instanceof Element ? e.target.closest('[data-action]') : null;
    if (!target || !root.contains(target)) return;
    const lesson = s().lesson;
    const p = lesson ? s().lessonProgress[lesson.id] ?? {} : {};
    switch (target.dataset.action) {
      case 'close': show(false); break;
      case 'open': start(target.dataset.id); break;
      case 'back': close(); showList(); break;
      case 'leave': leave(); break;
      case 'hint': touch(lesson.id, { hints: Math.min(p.hints ?? 0, lesson.hints.length) + 1 }); render(); break;
      case 'solution': touch(lesson.id, { solution: true }); render(); break;
      case 'next': touch(lesson.id, { step: stepOf(p, lesson.steps.length) + 1 }); render(); break;
      case 'chart': spotlight(CHART_TARGET[target.dataset.chart]); break;
      case 'control': {
        const row = document.querySelector(`.field[data-path="${CSS.escape(target.dataset.path)}"]`);
        const details = row?.closest('details');
        if (details) details.open = true;
        row?.scrollIntoView({ behavior: 'smooth', block: 'center' });
        row?.querySelector('input[type=number], select')?.focus();
        break;
      }
      default: break;
    }
  }

  const interval = timers.setInterval(tick, CHECK_MS);
  const offs = [
    listen(button, 'click', () => { if (isOpen() && !s().lesson) show(false); else showList(); }),
    listen(root, 'click', onClick),
    store.on(EVENTS.phase, relock),
  ];
  return {
    start,
    leave,
    showList,
    destroy() {
      timers.clearInterval(interval);
      offs.forEach((off) => off());
      said.destroy();
      region.remove();
      unlock();
      if (s().lesson) delete document.body.dataset.lesson;
      root.replaceChildren();
    },
  };
}

/** A CSS selector that finds `node` again in a rebuilt panel: its id, a data attribute that names it, its classes. */
function focusKey(node) {
  const tag = node.tagName.toLowerCase();
  if (node.id) return `#${CSS.escape(node.id)}`;
  for (const name of ['data-key', 'data-id', 'data-path', 'data-chart']) {
    if (node.hasAttribute(name)) return `${tag}[${name}="${CSS.escape(node.getAttribute(name))}"]`;
  }
  return node.classList.length ? `${tag}.${[...node.classList].map((c) => CSS.escape(c)).join('.')}` : null;
}

/**
 * Before `root` is rebuilt: what puts the focus back after, when it was inside: on the element that stands for the
 * one focused, else on the first button where that one was (a hint button that became the solution's), else on
 * the panel's heading; never on <body>.
 */
function focusKeeper(root) {
  const was = root.contains(document.activeElement) ? document.activeElement : null;
  if (!was) return () => {};
  const key = focusKey(was);
  const box = was.parentElement?.classList.length ? focusKey(was.parentElement) : null;
  return () => {
    const again = (key && root.querySelector(key)) || (box && root.querySelector(`${box} button`)) || root.querySelector('h2');
    again?.focus();
  };
}

function spotlight(selector) {
  const node = document.querySelector(selector);
  if (!node) return;
  node.scrollIntoView({ behavior: 'smooth', block: 'center' });
  node.classList.remove('spot');
  void node.offsetWidth; // restart the animation
  node.classList.add('spot');
}

// Lessons: guided, checked exercises (GET /api/lessons). A lesson loads its scenario into the controls, locks
// every control but the ones it lets the student move, shows its steps beside the charts, and checks its goal
// on the run as it goes (POST /api/lessons/{id}/check: the values so far, the verdict once the run has ended).
// Progress (passed, hints shown) is kept in this browser's localStorage. A link opens a lesson: ?lesson=ID.

import { announcer } from './announce.js';
import { api } from './api.js';
import { escapeHtml } from './dom.js';
import { fmt } from './plot.js';
import { pageAddress } from './router.js';
import { diffOverrides } from './scenario.js';

const STORE_KEY = 'pm1r-lessons';
const CHECK_MS = 1000; // how often a running run is checked against the goal
const CHART_NAMES = { output: 'the output chart', voltage: 'the voltage chart', error: 'the error chart',
  disturbance: 'the disturbance chart', metrics: 'the metrics table', arm: 'the arm',
  analysis: 'the Analysis panel' };
const CHART_TARGET = { output: '#charts .chart-output', voltage: '#charts .chart-voltage', error: '#charts .chart-error',
  disturbance: '#charts .chart-disturbance', metrics: '.metrics-card', arm: '.arms-card',
  analysis: '#analysis' };

/** Progress per lesson id: {passed, hints, opened}; in localStorage, so it survives a reload. */
export function loadProgress(storage = globalThis.localStorage) {
  try {
    const data = JSON.parse(storage?.getItem(STORE_KEY) ?? '{}');
    return data && typeof data === 'object' && !Array.isArray(data) ? data : {};
  } catch {
    return {};
  }
}

export function saveProgress(progress, storage = globalThis.localStorage) {
  storage?.setItem(STORE_KEY, JSON.stringify(progress));
}

/** Whether the field at `path` may be moved under a lesson that allows `controls` (a control or inside one). */
export function allowed(controls, path) {
  return controls.some((c) => path === c || path.startsWith(`${c}.`));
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

export class Lessons {
  /**
   * `root`: the panel; `loadScenario(preset, overrides)`: load a preset with overrides into the controls (the
   * page's own loader); `getRun()`: the RunData on screen; `getPhase()`: idle, starting, running, paused,
   * finished; `onError(err)`.
   */
  constructor({ root, button, loadScenario, getRun, getPhase, onError }) {
    Object.assign(this, { root, button, loadScenario, getRun, getPhase, onError });
    this.items = [];
    this.lesson = null;
    this.progress = loadProgress();
    this.result = null; // the last check of the run on screen
    this.checking = false;
    this.finalFor = null; // the run whose final verdict is shown
    this.lockedNodes = [];
    // the goal in words for screen readers, outside the panel that is rebuilt: said on change, every few seconds
    const region = Object.assign(document.createElement('p'), { className: 'sr', id: 'lesson-said' });
    region.setAttribute('role', 'status');
    root.after(region);
    this.said = announcer(region);
    button.addEventListener('click', () => this.toggle());
    setInterval(() => this.tick(), CHECK_MS);
  }

  get open() {
    return !this.root.hidden;
  }

  toggle() {
    if (this.open && !this.lesson) this.hide();
    else this.showList();
  }

  hide() {
    this.root.hidden = true;
    this.button.setAttribute('aria-expanded', 'false');
  }

  async showList() {
    this.root.hidden = false;
    this.button.setAttribute('aria-expanded', 'true');
    try {
      const data = await api.lessons();
      this.items = data.items;
      this.refused = data.refused;
    } catch (err) {
      this.onError(err);
      return;
    }
    if (this.lesson) { this.render(); return; }
    const rows = this.items.map((item) => {
      const p = this.progress[item.id] ?? {};
      const mark = p.passed ? '<span class="lesson-mark passed" title="passed">✓ passed</span>'
        : p.opened ? '<span class="lesson-mark started">started</span>' : '';
      return `<li data-lesson="${escapeHtml(item.id)}"><button type="button" class="lesson-open" data-id="${escapeHtml(item.id)}">
        <strong>${escapeHtml(item.title)}</strong>${mark}<span class="help">${escapeHtml(item.teaches)}</span></button></li>`;
    }).join('');
    const passed = this.items.filter((item) => this.progress[item.id]?.passed).length;
    const refused = (this.refused ?? []).map((r) => `<li>${escapeHtml(r.error)}</li>`).join('');
    const refocus = focusKeeper(this.root);
    this.root.innerHTML = `<div class="card-head"><h2 id="lesson-h" tabindex="-1">Lessons</h2>
        <button type="button" class="lesson-close" aria-label="Close the lessons">×</button></div>
      <p class="help">Guided exercises with a goal that the run is checked against. Passed: <span id="lessons-passed">${passed}</span> of ${this.items.length}.</p>
      <ol class="lesson-list">${rows}</ol>
      ${refused ? `<details class="lesson-refused"><summary>Lesson files not loaded</summary><ul>${refused}</ul></details>` : ''}`;
    this.root.querySelector('.lesson-close').addEventListener('click', () => this.hide());
    for (const b of this.root.querySelectorAll('.lesson-open')) b.addEventListener('click', () => this.start(b.dataset.id));
    refocus();
  }

  /** Open the lesson `id`: its scenario in the controls, everything else locked, its steps shown. */
  async start(id) {
    let lesson;
    let base;
    try {
      lesson = await api.lesson(id);
      base = await api.preset(lesson.preset);
    } catch (err) {
      this.onError(err);
      return false;
    }
    this.unlock();
    delete document.body.dataset.lesson;
    this.lesson = lesson;
    this.result = null;
    this.finalFor = null;
    this.touch(id, { opened: true });
    try {
      await this.loadScenario(lesson.preset, diffOverrides(base, lesson.scenario));
    } catch (err) {
      this.lesson = null;
      this.onError(err);
      return false;
    }
    pageAddress().set({ params: { lesson: id } });
    this.root.hidden = false;
    this.button.setAttribute('aria-expanded', 'true');
    document.body.dataset.lesson = id;
    this.render();
    this.lock();
    return true;
  }

  /** Leave the lesson: every control free again; the scenario stays as it is. */
  leave() {
    this.unlock();
    this.lesson = null;
    delete document.body.dataset.lesson;
    pageAddress().set({ params: { lesson: null } });
    this.showList();
  }

  touch(id, fields) {
    this.progress = loadProgress();
    this.progress[id] = { ...(this.progress[id] ?? {}), ...fields };
    saveProgress(this.progress);
  }

  // ---- locking ------------------------------------------------------------------------------------------------

  /** Disable every control the lesson does not allow (shown, greyed, with a title saying why). */
  lock() {
    if (!this.lesson) return;
    const controls = this.lesson.controls;
    const disable = (node, why = 'Locked by the lesson') => {
      if (!node || node.disabled) return;
      node.disabled = true;
      node.dataset.lessonLocked = '1';
      node.dataset.lessonTitle = node.title ?? '';
      node.title = why;
      this.lockedNodes.push(node);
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

  unlock() {
    for (const node of this.lockedNodes) {
      if (node.dataset.lessonLocked !== '1') continue;
      node.disabled = false;
      node.title = node.dataset.lessonTitle ?? '';
      delete node.dataset.lessonLocked;
      delete node.dataset.lessonTitle;
    }
    this.lockedNodes = [];
    document.querySelectorAll('.field.locked, .field.lesson-control').forEach((row) => row.classList.remove('locked', 'lesson-control'));
  }

  /** Lock again after the page re-enabled a control (a run ended, terms rebuilt). */
  relock() {
    if (!this.lesson) return;
    this.lockedNodes = this.lockedNodes.filter((n) => n.isConnected && n.disabled);
    this.lock();
  }

  // ---- the lesson view -----------------------------------------------------------------------------------------

  controlLabel(path) {
    const row = document.querySelector(`.field[data-path="${CSS.escape(path)}"]`);
    const label = row?.querySelector('label')?.textContent?.trim() ?? path;
    const lane = path.startsWith('lanes.') ? ` (${path.split('.')[1].toUpperCase()})` : '';
    return `${label}${lane}`;
  }

  render() {
    const l = this.lesson;
    const p = this.progress[l.id] ?? {};
    const hints = Math.min(p.hints ?? 0, l.hints.length);
    const steps = l.steps.map((s) => `<li>${escapeHtml(s.text)}${s.chart ? ` <button type="button" class="lesson-chip" data-chart="${s.chart}">look at ${CHART_NAMES[s.chart]}</button>` : ''}${
      s.equation ? `<span class="eq">eq. ${escapeHtml(s.equation)}</span>` : ''}</li>`).join('');
    const controls = l.controls.map((c) => `<li><button type="button" class="lesson-chip control" data-path="${escapeHtml(c)}">${escapeHtml(this.controlLabel(c))}</button></li>`).join('');
    const span = l.goal.t0 !== null || l.goal.t1 !== null
      ? ` over ${fmt(l.goal.t0 ?? 0)} s ≤ t < ${fmt(l.goal.t1 ?? l.scenario.duration)} s` : ' over the whole run';
    const shownHints = l.hints.slice(0, hints).map((h) => `<li>${escapeHtml(h)}</li>`).join('');
    const solution = p.solution ? `<p class="lesson-solution">Solution: ${Object.entries(l.solution).map(([k, v]) =>
      `${escapeHtml(this.controlLabel(k))} = <code>${escapeHtml(JSON.stringify(v))}</code>`).join(', ')}${
      l.solution_at !== null ? `, set while the run goes at t = ${fmt(l.solution_at)} s` : ''}</p>` : '';
    const more = hints < l.hints.length
      ? `<button type="button" class="lesson-hint">Show a hint (${hints + 1} of ${l.hints.length})</button>`
      : p.solution ? '' : '<button type="button" class="lesson-show-solution">Show the solution</button>';
    const refocus = focusKeeper(this.root);
    this.root.innerHTML = `<div class="card-head"><h2 id="lesson-h" tabindex="-1">${escapeHtml(l.title)}</h2>
        <button type="button" class="lesson-back" title="Back to the list of lessons">All lessons</button></div>
      <p class="lesson-teaches">${escapeHtml(l.teaches)}</p>
      <ol class="lesson-steps">${steps}</ol>
      <div class="lesson-controls"><span>You may move:</span><ul>${controls}</ul><span class="help">The other controls are locked for this lesson.</span></div>
      <section class="lesson-goal"><h3>Goal<span class="help">${span}</span></h3><div id="lesson-goal"></div></section>
      <div class="lesson-hints"><ol>${shownHints}</ol>${more}${solution}</div>
      <p class="lesson-closing" hidden></p>
      <p><button type="button" class="lesson-leave">Leave the lesson</button></p>`;
    this.root.querySelector('.lesson-back').addEventListener('click', () => { this.lesson = null; this.unlock(); this.showList(); });
    this.root.querySelector('.lesson-leave').addEventListener('click', () => this.leave());
    this.root.querySelector('.lesson-hint')?.addEventListener('click', () => { this.touch(l.id, { hints: hints + 1 }); this.render(); });
    this.root.querySelector('.lesson-show-solution')?.addEventListener('click', () => { this.touch(l.id, { solution: true }); this.render(); });
    for (const b of this.root.querySelectorAll('.lesson-chip[data-chart]')) b.addEventListener('click', () => spotlight(CHART_TARGET[b.dataset.chart]));
    for (const b of this.root.querySelectorAll('.lesson-chip.control')) {
      b.addEventListener('click', () => {
        const row = document.querySelector(`.field[data-path="${CSS.escape(b.dataset.path)}"]`);
        const details = row?.closest('details');
        if (details) details.open = true;
        row?.scrollIntoView({ behavior: 'smooth', block: 'center' });
        row?.querySelector('input[type=number], select')?.focus();
      });
    }
    this.renderGoal();
    refocus();
  }

  /** The goal: each condition with its value so far and its target, and the verdict. */
  renderGoal() {
    const box = this.root.querySelector('#lesson-goal');
    if (!box || !this.lesson) return;
    const r = this.result && this.result.run === this.getRun()?.id ? this.result : null;
    const rows = this.lesson.goal.conditions.map((c, i) => {
      const got = r?.conditions?.[i];
      const state = !got ? 'pending' : got.met ? 'met' : 'unmet';
      const target = got && typeof got.target === 'number' ? valueText(got.target, c.unit) : escapeHtml(String(got?.target ?? c.target));
      return `<tr class="${state}" data-condition="${i}"><td class="cond"><code>${escapeHtml(c.text)}</code></td>
        <td class="value">${got ? escapeHtml(valueText(got.value, got.unit)) : '–'}</td>
        <td class="target">${escapeHtml(c.op)} ${target}</td>
        <td class="verdict" aria-label="${state}">${state === 'met' ? '✓' : state === 'unmet' ? '✗' : '·'}</td></tr>`;
    }).join('');
    let status = 'Press Start: the goal is checked while the run goes.';
    let cls = 'waiting';
    if (r?.passed) { status = 'Passed! The run meets the goal.'; cls = 'passed'; }
    else if (r?.final) { status = `Not passed yet. ${r.message}.`; cls = 'failed'; }
    else if (r) { status = `Running: the values so far (t = ${fmt(r.t, 3)} s); the verdict comes when the run ends.`; cls = 'running'; }
    box.innerHTML = `<p class="lesson-status ${cls}" id="lesson-status">${escapeHtml(status)}</p>
      <table class="lesson-conditions"><thead><tr><th scope="col">condition</th><th scope="col">value</th><th scope="col">target</th><th scope="col"><span class="sr">met</span></th></tr></thead><tbody>${rows}</tbody></table>`;
    const met = r?.conditions?.filter((c) => c.met).length ?? 0;
    const n = this.lesson.goal.conditions.length;
    this.said.say(r?.passed || r?.final || !r ? status
      : `Running: ${met} of ${n} condition${n === 1 ? '' : 's'} met so far; the verdict comes when the run ends.`);
    const closing = this.root.querySelector('.lesson-closing');
    closing.hidden = !r?.passed;
    closing.textContent = r?.passed ? this.lesson.closing : '';
  }

  /** Check the run on screen: while it goes, and once more when it has ended. */
  async tick() {
    if (!this.lesson || this.checking) return;
    const run = this.getRun();
    const phase = this.getPhase();
    if (!run?.id || !['running', 'paused', 'finished'].includes(phase)) return;
    if (phase === 'finished' && this.finalFor === run.id) return;
    this.checking = true;
    const lesson = this.lesson;
    try {
      const result = await api.checkLesson(lesson.id, run.id);
      if (this.lesson !== lesson || this.getRun()?.id !== run.id) return;
      this.result = result;
      if (result.final) this.finalFor = run.id;
      if (result.passed) this.touch(lesson.id, { passed: true });
      this.renderGoal();
    } catch (err) {
      // a run that has just started may not be known yet; any other error is shown once, then checked again
      if (err?.status !== 404) this.onError(err);
    } finally {
      this.checking = false;
    }
  }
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

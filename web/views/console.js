// The teacher's console (#/class/ID) and the projector's view (#/spotlight/ID), in place of the dashboard: the class
// chosen or made, its join code large with rotate and close, a tile per student (connected, the live run and its
// sparkline, the lesson and step, what they passed), sorted and filtered, and the buttons that act on the class
// (pause all, resume all, push, spotlight, a run stopped or deleted). What it shows comes from console.js's
// ClassFeed; a student or the solo user is told in a sentence that the console is the teacher's.

import { EVENTS } from '../events.js';
import { announcer } from '../announce.js';
import { ApiError } from '../api.js';
import { laneColor } from '../catalog.js';
import {
  activity, arrange, ClassFeed, POLL_MS, connected, describePush, liveRun, ProgressClock, sparkPoints, sparkRange, Sparks,
  watchUrl,
} from '../console.js';
import { el, listen, setText, svg } from '../dom.js';
import { diffOverrides } from '../scenario.js';
import * as spotlightView from '../spotlight.js';

export const CLASS_KEY = 'pm1r-console-class';
const SPARK_W = 160;
const SPARK_H = 22;
const WORDS = { running: 'running', paused: 'paused', queued: 'queued', passed: 'no live run', started: 'no live run',
  none: 'no live run' };

const ago = (iso, now) => {
  const s = Math.max(0, Math.round((now - Date.parse(iso)) / 1000));
  return s < 90 ? `${s} s ago` : `${Math.round(s / 60)} min ago`;
};

/**
 * `root`: the page (#console and #spotlight, main.layout and the header's parts they take the place of);
 * `api`: api.js's api; `shareHash()`: the dashboard's address to go back to.
 */
export function mount(root, store, { api, shareHash = () => '#/live' }) {
  const box = root.getElementById('console');
  const covered = [root.querySelector('main.layout'), root.querySelector('.run-controls')];
  const spot = spotlightView.mount(root.getElementById('spotlight'), store, { api,
    cover: [...covered, root.querySelector('.top-tools')] });
  let shown = false;
  let feed = null;
  let classId = null;
  let klass = null;
  let lessons = [];
  const sparks = new Sparks();
  const clock = new ProgressClock();
  const tiles = new Map(); // student id -> { li, parts }
  let said = null;
  let ageTimer = null;

  const q = (sel) => box.querySelector(sel);
  const fail = (error) => store.emit(EVENTS.problem, { error, atControl: false });

  /** The page's view changed: the console (or the projector) shown for `route`, or given back to the dashboard. */
  function route(r) {
    if (r.view === 'spotlight') {
      hide();
      spot.show(r.id ?? remembered());
      return true;
    }
    spot.hide();
    if (r.view === 'class') { show(r.id); return true; }
    hide();
    return false;
  }

  function remembered() {
    try { return localStorage.getItem(CLASS_KEY); } catch { return null; }
  }

  function cover(on) {
    const joining = !root.getElementById('join').hidden;
    for (const part of covered) if (part && !(joining && !on)) part.hidden = on;
  }

  async function show(id) {
    cover(true);
    box.hidden = false;
    shown = true;
    const me = store.state.me;
    if (me?.role !== 'teacher') {
      close();
      const why = me?.mode === 'solo' ? 'This server runs solo (one person, no classes): there is no class to watch.'
        : 'Sign in with the teacher\'s link to see it; your own runs are on the dashboard.';
      box.replaceChildren(el('h2', { id: 'console-h', text: 'Class console' }),
        el('p', { className: 'console-refused', text: `The class console is the teacher's. ${why}` }),
        el('a', { className: 'button', href: shareHash() ?? '#/live', text: 'Back to the dashboard' }));
      return;
    }
    let list;
    try {
      [list, lessons] = await Promise.all([api.classes(), api.lessons().then((d) => d.items ?? []).catch(() => [])]);
    } catch (err) {
      fail(err);
      return;
    }
    if (!shown) return;
    const chosen = list.find((c) => c.id === id) ?? list.find((c) => c.id === remembered()) ?? list[0] ?? null;
    build(list, chosen);
    if (chosen) watch(chosen.id);
  }

  function hide() {
    if (!shown) return;
    shown = false;
    close();
    box.hidden = true;
    cover(false);
  }

  function close() {
    feed?.close();
    feed = null;
    clearInterval(ageTimer);
    ageTimer = null;
    said?.destroy();
  }

  // ---- the frame: class, code, actions, sort and filter ---------------------------------------------------------

  function build(list, chosen) {
    const options = list.map((c) => el('option', { value: c.id, text: c.name, selected: c.id === chosen?.id }));
    const lessonOptions = lessons.map((l) => el('option', { value: `lesson:${l.id}`, text: `the lesson: ${l.title}` }));
    const region = el('p', { className: 'sr', id: 'console-said', role: 'status', 'aria-live': 'polite' });
    box.replaceChildren(
      el('div', { className: 'card-head' }, [
        el('h2', { id: 'console-h', text: 'Class console' }),
        el('a', { className: 'button', id: 'console-back', href: shareHash() ?? '#/live', text: 'Back to the dashboard' }),
      ]),
      el('div', { className: 'console-class' }, [
        list.length ? el('label', { for: 'console-class', text: 'Class ' }) : null,
        list.length ? el('select', { id: 'console-class' }, options) : el('p', { text: 'No class yet: make one.' }),
        el('form', { id: 'console-new', className: 'inline-form' }, [
          el('label', { for: 'console-new-name', text: 'New class' }),
          el('input', { id: 'console-new-name', type: 'text', maxlength: '80', autocomplete: 'off' }),
          el('button', { type: 'submit', text: 'Make the class' }),
        ]),
      ]),
      chosen ? el('div', { className: 'console-code' }, [
        el('span', { className: 'console-code-label', id: 'console-code-label', text: 'Join code' }),
        el('output', { id: 'console-code', className: 'join-code-big', 'aria-labelledby': 'console-code-label',
          text: 'reading…' }),
        el('button', { id: 'btn-rotate', type: 'button', title: 'A new code; the old one admits no one', text: 'New code' }),
        el('button', { id: 'btn-close-code', type: 'button', title: 'No one may join until a new code is made', text: 'Close joining' }),
        el('a', { className: 'button', id: 'console-csv', href: api.progressCsvUrl(chosen.id),
          download: `pm1r-class-${chosen.id}-progress.csv`, text: 'Progress (CSV)' }),
      ]) : null,
      chosen ? el('div', { className: 'console-actions', role: 'group', 'aria-label': 'The whole class' }, [
        el('button', { id: 'btn-pause-all', type: 'button', text: 'Pause all' }),
        el('button', { id: 'btn-resume-all', type: 'button', text: 'Resume all' }),
        el('label', { for: 'push-what', text: 'Push' }),
        el('select', { id: 'push-what' }, [el('option', { value: 'scenario', text: 'this dashboard\'s scenario' }),
          ...lessonOptions]),
        el('label', { className: 'inline' }, [el('input', { id: 'push-lock', type: 'checkbox' }), ' lock their controls']),
        el('button', { id: 'btn-push', type: 'button', text: 'Push to every student' }),
        el('button', { id: 'btn-unpush', type: 'button', text: 'Take back and unlock' }),
      ]) : null,
      chosen ? el('p', { id: 'console-state', className: 'console-state' }) : null,
      chosen ? el('div', { className: 'console-view', role: 'group', 'aria-label': 'Sort and filter the students' }, [
        el('label', { for: 'console-sort', text: 'Sort by' }),
        el('select', { id: 'console-sort' }, [['name', 'name'], ['status', 'status'], ['progress', 'progress']]
          .map(([v, t]) => el('option', { value: v, text: t }))),
        el('label', { for: 'console-filter', text: 'Show' }),
        el('select', { id: 'console-filter' }, [['all', 'everyone'], ['not-started', 'not started'],
          ['running', 'running'], ['passed', 'passed'], ['stuck', 'stuck']].map(([v, t]) => el('option', { value: v, text: t }))),
        el('label', { for: 'console-stuck', text: 'stuck for' }),
        el('input', { id: 'console-stuck', type: 'number', min: '1', max: '120', step: '1', value: '5',
          'aria-describedby': 'console-stuck-help' }),
        el('span', { id: 'console-stuck-help', className: 'help', text: 'minutes with no pass and no step (as this console saw)' }),
        el('label', { className: 'inline' }, [el('input', { id: 'spot-hide', type: 'checkbox' }), ' hide names on the projector']),
        el('a', { className: 'button', id: 'console-projector', href: `#/spotlight/${chosen.id}`, target: '_blank',
          rel: 'noopener', text: 'Projector view' }),
      ]) : null,
      chosen ? el('p', { id: 'console-feed', className: 'help' }) : null,
      chosen ? el('ul', { id: 'console-tiles', className: 'tiles', 'aria-label': 'The students' }) : null,
      region,
    );
    said = announcer(region);
    tiles.clear();
    const on = (sel, type, fn) => { const n = q(sel); if (n) listen(n, type, fn); };
    on('#console-class', 'change', (e) => { location.hash = `#/class/${e.target.value}`; });
    on('#console-new', 'submit', makeClass);
    on('#btn-rotate', 'click', () => act(() => api.rotateCode(classId), 'A new join code.'));
    on('#btn-close-code', 'click', () => act(() => api.closeCode(classId), 'Joining closed.'));
    on('#btn-pause-all', 'click', () => act(() => api.pauseClass(classId), (r) => `Paused ${runs(r.changed.length)}.`));
    on('#btn-resume-all', 'click', () => act(() => api.resumeClass(classId), (r) => `Resumed ${runs(r.changed.length)}.`));
    on('#btn-push', 'click', push);
    on('#btn-unpush', 'click', () => act(() => api.pushClass(classId, {}), 'Push taken back; the controls are free.'));
    for (const sel of ['#console-sort', '#console-filter', '#console-stuck']) on(sel, 'change', render);
    on('#console-tiles', 'click', onTile);
  }

  const runs = (n) => `${n} run${n === 1 ? '' : 's'}`;

  async function makeClass(event) {
    event.preventDefault();
    const input = q('#console-new-name');
    const name = input.value.trim();
    if (!name) {
      input.setAttribute('aria-invalid', 'true');
      store.emit(EVENTS.notice, { text: 'New class: type its name (as you will see it in the list).' });
      input.focus();
      return;
    }
    input.removeAttribute('aria-invalid');
    try {
      const made = await api.createClass(name);
      location.hash = `#/class/${made.id}`;
    } catch (err) {
      fail(err);
    }
  }

  /** Do `call`, then say `done` (text, or a function of the answer) and read the roster again. */
  async function act(call, done) {
    try {
      const answer = await call();
      said?.say(typeof done === 'function' ? done(answer) : done);
      store.emit(EVENTS.clearErrors);
    } catch (err) {
      fail(err);
    }
    await feed?.refresh();
  }

  function push() {
    const what = q('#push-what').value;
    const locked = q('#push-lock').checked;
    const s = store.state;
    let body;
    if (what.startsWith('lesson:')) body = { lesson: what.slice('lesson:'.length), locked };
    else if (s.base && s.scenario) body = { preset: s.presetName, overrides: diffOverrides(s.base, s.scenario), locked };
    else { fail(new Error('Push: the dashboard has no scenario loaded yet; open it once, then push.')); return; }
    act(() => api.pushClass(classId, body), `Pushed ${describePush(body)}${locked ? ', controls locked' : ''}.`);
  }

  async function onTile(event) {
    const b = event.target instanceof Element ? event.target.closest('button[data-act]') : null;
    if (!b) return;
    const run = b.dataset.run;
    const name = b.dataset.name;
    if (b.dataset.act === 'spotlight') {
      const hide = q('#spot-hide').checked;
      await act(() => api.spotlight(classId, { run_id: run, hide_names: hide }),
        `${name}'s run is on the projector${hide ? ', names hidden' : ''}.`);
    } else if (b.dataset.act === 'stop') {
      await act(() => api.stop(run), `${name}'s run stopped.`);
    } else if (b.dataset.act === 'delete') {
      if (b.dataset.armed !== '1') { // a second press deletes: a student's work is not lost to a slip
        b.dataset.armed = '1';
        b.textContent = 'Press again to delete';
        b.setAttribute('aria-label', `Press again to delete ${name}'s run`);
        setTimeout(() => {
          if (!b.isConnected) return;
          delete b.dataset.armed;
          b.textContent = 'Delete';
          b.setAttribute('aria-label', `Delete ${name}'s run`);
        }, 5000);
        return;
      }
      await act(async () => { await stopped(run); return api.remove(run); }, `${name}'s run deleted.`);
    }
  }

  /** Stop run `id` and wait (a few seconds at most) until it is no longer live: a live run cannot be deleted. */
  async function stopped(id) {
    try { await api.stop(id); } catch (err) { if (!(err instanceof ApiError && err.status === 409)) throw err; }
    const deadline = Date.now() + 5000;
    while (Date.now() < deadline) {
      const r = await api.run(id);
      if (!['queued', 'running', 'paused'].includes(r.status)) return;
      await new Promise((resolve) => { setTimeout(resolve, 200); });
    }
  }

  // ---- the feed and the tiles ------------------------------------------------------------------------------------

  function watch(id) {
    feed?.close();
    classId = id;
    try { localStorage.setItem(CLASS_KEY, id); } catch { /* (storage refused: the first class next time) */ }
    feed = new ClassFeed({
      url: async () => watchUrl(document.baseURI, id, (await api.streamTicket()).ticket),
      socket: (href) => new WebSocket(href),
      getClass: () => api.classRoster(id),
      onClass: (c) => { klass = c; clock.observe(c.students, Date.now()); sparks.retain(liveIds(c)); render(); },
      onTick: (r) => { sparks.merge(r); drawSparks(); },
      onMode: (mode) => {
        const line = q('#console-feed');
        if (line) setText(line, mode === 'stream' ? 'Live: the class stream, with sparklines of e and u.'
          : `Read every ${POLL_MS / 1000} s (this server has no class stream: no sparklines).`);
        box.dataset.feed = mode;
      },
      onError: (err) => { if (err instanceof ApiError && err.status !== 429) fail(err); },
    });
    feed.start();
    clearInterval(ageTimer);
    ageTimer = setInterval(render, 5000); // "connected" ages between two reads of the roster
  }

  const liveIds = (c) => (c.students ?? []).flatMap((s) => (s.live ?? []).map((r) => r.id));

  function render() {
    if (!klass || !shown) return;
    const now = Date.now();
    setText(q('#console-code'), klass.code ?? 'closed');
    q('#console-code').classList.toggle('closed', !klass.code);
    const spotName = klass.spotlight ? `${klass.spotlight.owner_name ?? 'a'}'s run${klass.spotlight.hide_names ? ' (names hidden)' : ''}` : 'nothing';
    setText(q('#console-state'), `Pushed: ${describePush(klass.push)}${klass.locked ? ', controls locked' : ''}. `
      + `On the projector: ${spotName}.`);
    const minutes = Number(q('#console-stuck').value);
    let shownList;
    try {
      shownList = arrange(klass.students, { sort: q('#console-sort').value, filter: q('#console-filter').value,
        clock, now, minutes: Number.isFinite(minutes) && minutes > 0 ? minutes : 5 });
    } catch (err) {
      fail(err);
      return;
    }
    const list = q('#console-tiles');
    const focused = root.activeElement;
    const keep = new Set(shownList.map((s) => s.id));
    for (const [id, t] of tiles) if (!keep.has(id)) { t.li.remove(); tiles.delete(id); }
    shownList.forEach((s, i) => {
      const t = tiles.get(s.id) ?? tile(s);
      update(t, s, now);
      if (list.children[i] !== t.li) list.insertBefore(t.li, list.children[i] ?? null);
    });
    if (focused && focused !== root.activeElement && focused.isConnected) focused.focus();
    drawSparks();
    const all = klass.students ?? [];
    const on = all.filter((s) => connected(s, now)).length;
    const going = all.filter((s) => activity(s) === 'running').length;
    const passed = all.filter((s) => (s.passed ?? []).length).length;
    said?.say(`${all.length} students: ${on} connected, ${going} running, ${passed} passed.`);
  }

  function tile(s) {
    const parts = {
      name: el('h3', { className: 'tile-name' }),
      conn: el('span', { className: 'tile-conn' }),
      run: el('span', { className: 'tile-run' }),
      spark: svg('svg', { className: 'spark', viewBox: `0 0 ${SPARK_W} ${2 * SPARK_H + 4}`, role: 'img',
        'aria-label': 'e and u of the live run' }),
      lesson: el('span', { className: 'tile-lesson' }),
      passed: el('span', { className: 'tile-passed' }),
      buttons: el('div', { className: 'tile-buttons' }),
    };
    const li = el('li', { className: 'tile', 'data-student': s.id }, [parts.name, el('p', {}, [parts.conn, ' ', parts.run]),
      parts.spark, el('p', {}, [parts.lesson]), el('p', {}, [parts.passed]), parts.buttons]);
    const t = { li, parts, runId: undefined };
    tiles.set(s.id, t);
    return t;
  }

  function update(t, s, now) {
    const { parts, li } = t;
    const run = liveRun(s);
    const on = connected(s, now);
    li.dataset.status = run?.status ?? 'none';
    li.dataset.connected = on ? '1' : '0';
    setText(parts.name, s.name);
    setText(parts.conn, on ? '● connected' : s.last_seen ? `○ away (seen ${ago(s.last_seen, now)})` : '○ not seen');
    setText(parts.run, run ? `${WORDS[run.status] ?? run.status} t = ${run.t.toFixed(1)} / ${run.duration} s` : 'no live run');
    setText(parts.lesson, s.lesson ? `lesson ${s.lesson}${s.step !== null && s.step !== undefined ? `, step ${s.step + 1}` : ''}` : 'no lesson');
    setText(parts.passed, (s.passed ?? []).length ? `passed: ${s.passed.join(', ')}` : 'passed: none yet');
    parts.spark.dataset.run = run?.id ?? '';
    t.duration = run?.duration;
    if (t.runId !== (run?.id ?? null)) {
      t.runId = run?.id ?? null;
      parts.buttons.replaceChildren(...(run ? [
        el('button', { type: 'button', 'data-act': 'spotlight', 'data-run': run.id, 'data-name': s.name,
          text: 'Spotlight', 'aria-label': `Spotlight ${s.name}'s run (on the projector)` }),
        el('button', { type: 'button', 'data-act': 'stop', 'data-run': run.id, 'data-name': s.name,
          text: 'Stop', 'aria-label': `Stop ${s.name}'s run` }),
        el('button', { type: 'button', 'data-act': 'delete', 'data-run': run.id, 'data-name': s.name,
          text: 'Delete', 'aria-label': `Delete ${s.name}'s run` }),
      ] : []));
    }
  }

  function drawSparks() {
    for (const t of tiles.values()) {
      const data = t.runId ? sparks.get(t.runId) : null;
      const g = t.parts.spark;
      if (!data) { if (g.childNodes.length) g.replaceChildren(); continue; }
      if (t.duration !== undefined) { // the stream's time is newer than the roster's
        setText(t.parts.run, `${WORDS[data.status] ?? data.status} t = ${data.t.toFixed(1)} / ${t.duration} s`);
      }
      const lines = [];
      const lanes = Object.entries(data.lanes);
      const ends = lanes.flatMap(([, b]) => (b.t.length ? [b.t[0], b.t[b.t.length - 1]] : []));
      const t0 = Math.min(...ends);
      const t1 = Math.max(...ends);
      for (const [row, signal] of [[0, 'e'], [1, 'u']]) {
        const [lo, hi] = sparkRange(data, signal) ?? [-1, 1];
        for (const [lane, b] of lanes) {
          const points = sparkPoints(b.t, b[signal], { width: SPARK_W, height: SPARK_H, t0, t1, lo, hi });
          lines.push(svg('polyline', { points, fill: 'none', stroke: laneColor(lane), 'stroke-width': '1.2',
            transform: `translate(0 ${row * (SPARK_H + 4)})`, 'data-signal': signal, 'data-lane': lane }));
        }
      }
      g.replaceChildren(...lines);
    }
  }

  const offs = [store.on(EVENTS.me, () => { if (shown) show(classId); })];
  return { route, destroy: () => { close(); spot.hide(); offs.forEach((off) => off()); } };
}

// Class mode on the page: the join screen (class code and name, or the teacher's token), who is signed in (in the
// top bar, with Leave), and downloads that carry this browser's token. In solo mode nothing of it is shown.
// A student's page also follows their class (GET /api/me every ME_EVERY_MS, and when the page gets the focus): the
// teacher's push is used by their next Start, once per push, and while the class is locked the controls say so.

import { ApiError } from '../api.js';
import {
  displayName, forgetCredential, markPushUsed, normalizeCode, normalizeName, pendingPush, saveCredential,
} from '../classroom.js';
import { describePush } from '../console.js';
import { listen, setText } from '../dom.js';
import { carryToken } from '../downloads.js';
import { EVENTS } from '../events.js';
import { explainJoin, joinField } from '../refusals.js';

/** A student's page asks who it is (and so what its class pushes) this often [ms]. */
export const ME_EVERY_MS = 10_000;
const LOCKED_TITLE = 'Locked by your teacher';

/**
 * `root`: the page (#join with its two forms, #who, the header's .run-controls and .top-tools, main.layout);
 * `api`: api.js's api; `session`: the Session (a live run is stopped on Leave); `onSignedIn()`: a credential was
 * just kept (ask the server who we are and load the page); `applyPush(push)`: load a push's lesson or preset
 * with its overrides into the dashboard (async).
 */
export function mount(root, store, { api, session, onSignedIn, applyPush = async () => {} }) {
  const $ = (id) => root.getElementById(id);
  const join = $('join');
  const code = $('join-code');
  const name = $('join-name');
  const button = $('btn-join');
  const status = $('join-status');
  const teacher = $('teacher-token');
  const parts = [root.querySelector('main.layout'), root.querySelector('.run-controls'), root.querySelector('.top-tools')];
  const say = (text, soft = false) => store.emit(EVENTS.notice, { text, soft });
  let fresh = false; // a token typed just now, not yet taken by the server

  /** The join screen instead of the dashboard; `reason`: why (said in the page's alert region). */
  function showJoin(reason = null) {
    fresh = false;
    follow(null);
    for (const part of parts) part.hidden = true;
    $('who').hidden = true;
    root.querySelector('header.top').classList.remove('signed-in');
    join.hidden = false;
    store.update(EVENTS.joining, { joining: true });
    if (reason) say(reason);
    else store.emit(EVENTS.clearErrors);
    setText(status, '');
    button.disabled = false;
    code.focus();
  }

  /** The dashboard, with who is signed in in the top bar (nobody in solo mode). */
  function showDashboard(me) {
    fresh = false;
    join.hidden = true;
    store.update(EVENTS.joining, { joining: false });
    for (const part of parts) part.hidden = false;
    const who = displayName(me);
    $('who').hidden = !who;
    root.querySelector('header.top').classList.toggle('signed-in', Boolean(who));
    const where = me?.class?.name ? ` (${me.class.name})` : '';
    setText($('who-name'), who ? `${who}${where}` : '');
    $('who-name').title = who ? `${who}${where}` : ''; // (the whole of a long name, which the top bar cuts)
    $('btn-leave').textContent = me?.role === 'teacher' ? 'Sign out' : 'Leave';
    follow(me);
  }

  // ---- the class's push and lock (a student's page) ---------------------------------------------------------------

  let meTimer = null;
  const lockNote = Object.assign(root.createElement('p'), { id: 'class-lock', className: 'class-lock', hidden: true });
  lockNote.setAttribute('role', 'status');
  root.querySelector('main.layout .sidebar')?.prepend(lockNote);

  /** Follow the class of `me` (a student: their push and lock), or stop following (anyone else). */
  function follow(me) {
    clearInterval(meTimer);
    meTimer = null;
    classState(me);
    if (me?.role !== 'student') return;
    meTimer = setInterval(reread, ME_EVERY_MS);
  }

  async function reread() {
    if (store.state.me?.role !== 'student') return;
    try {
      const me = await api.me();
      if (me.role !== 'student') return; // (a token refused: api.js's onTokenRefused says so)
      store.update(EVENTS.me, { me });
      classState(me);
    } catch { /* the server does not answer: the page's banner says so; asked again later */ }
  }

  /** What the class says now: the lock on the controls, and a push waiting for the next Start. */
  function classState(me) {
    const c = me?.role === 'student' ? me.class : null;
    const push = pendingPush(me);
    const locked = Boolean(c?.locked);
    document.body.dataset.classLocked = locked ? '1' : '0';
    lockNote.hidden = !locked && !push;
    setText(lockNote, [locked ? 'Your teacher has locked the controls: your runs use the class\'s scenario, and '
      + 'changes during a run are refused.' : '', push ? `Your next Start uses what your teacher pushed: `
      + `${describePush(push)}.` : ''].filter(Boolean).join(' '));
    lock(locked);
  }

  /** Disable (or free) every control of the scenario and the lanes, the pace aside, with a title saying why. */
  function lock(locked) {
    const nodes = root.querySelectorAll('.sidebar .field[data-path]:not([data-path="pace"]) :is(input, select, button),'
      + ' #lanes :is(input, select, button), #disturbance-switch :is(input, button)');
    for (const node of nodes) {
      if (locked && !node.disabled) {
        node.disabled = true;
        node.dataset.classLocked = '1';
        node.dataset.classTitle = node.title ?? '';
        node.title = LOCKED_TITLE;
      } else if (!locked && node.dataset.classLocked === '1') {
        node.disabled = false;
        node.title = node.dataset.classTitle ?? '';
        delete node.dataset.classLocked;
        delete node.dataset.classTitle;
      }
    }
  }

  /**
   * Before a Start: the class asked for anew (a push made a moment ago counts), and a push this page has not used
   * loaded into the dashboard (its lesson opened, or its preset with the overrides); used once.
   */
  async function beforeStart() {
    if (store.state.me?.role !== 'student') return;
    await reread();
    const me = store.state.me;
    const push = pendingPush(me);
    if (!push) return;
    markPushUsed(me.class.id, push);
    say(`Starting with what your teacher pushed: ${describePush(push)}.`, true);
    try {
      await applyPush(push);
    } catch (err) {
      store.emit(EVENTS.problem, { error: err, atControl: false });
    }
    classState(me);
  }

  function invalid(field, text) {
    field.setAttribute('aria-invalid', 'true');
    say(text);
    field.focus();
  }

  async function onJoin(event) {
    event.preventDefault();
    for (const field of [code, name]) field.removeAttribute('aria-invalid');
    const c = normalizeCode(code.value);
    if (c.error) { invalid(code, c.error); return; }
    const n = normalizeName(name.value);
    if (n.error) { invalid(name, n.error); return; }
    code.value = c.code;
    store.emit(EVENTS.clearErrors);
    button.disabled = true;
    setText(status, `Joining class ${c.code}…`);
    try {
      const joined = await api.join(c.code, n.name);
      saveCredential({ role: 'student', token: joined.token, student: joined.student });
    } catch (err) {
      button.disabled = false;
      setText(status, '');
      if (err instanceof ApiError) invalid(joinField(err.detail) === 'name' ? name : code, explainJoin(err));
      else store.emit(EVENTS.problem, { error: err, atControl: false });
      return;
    }
    setText(status, `Joined as ${n.name}: loading the dashboard…`);
    onSignedIn();
  }

  function onTeacher(event) {
    event.preventDefault();
    const value = teacher.value.trim();
    if (!value) { invalid(teacher, 'Teacher token: paste the token pm1r serve printed (PM1R_TEACHER_TOKEN).'); return; }
    teacher.value = '';
    fresh = true; // (until the server has answered who we are)
    saveCredential({ role: 'teacher', token: value });
    setText(status, 'Checking the teacher token…');
    onSignedIn();
  }

  async function onLeave() {
    if (store.live) {
      say('Stopping your run before leaving…', true);
      await session.stop(); // (what it recorded stays the student's, for the teacher to see)
    }
    forgetCredential();
    location.reload(); // a clean page: no run, stream or list of the one who left
  }

  const offs = [
    listen($('join-form'), 'submit', onJoin),
    listen($('teacher-form'), 'submit', onTeacher),
    listen($('btn-leave'), 'click', onLeave),
    listen(globalThis, 'focus', () => { if (store.state.me?.role === 'student') reread(); }),
    store.on([EVENTS.preset, EVENTS.phase, EVENTS.run], (_, st) => { if (st.me?.class?.locked) lock(true); }),
    // a download carries the token (a link alone cannot): the file is fetched with it, then saved
    carryToken(root, { say: (text) => say(text, true), onError: (error) => store.emit(EVENTS.problem, { error, atControl: false }) }),
  ];
  return { showJoin, showDashboard, beforeStart, get fresh() { return fresh; },
    destroy: () => { clearInterval(meTimer); offs.forEach((off) => off()); } };
}

// Class mode on the page: the join screen (class code and name, or the teacher's token), who is signed in (in the
// top bar, with Leave), and downloads that carry this browser's token. In solo mode nothing of it is shown.

import { ApiError } from '../api.js';
import { displayName, forgetCredential, normalizeCode, normalizeName, saveCredential } from '../classroom.js';
import { listen, setText } from '../dom.js';
import { carryToken } from '../downloads.js';
import { EVENTS } from '../events.js';
import { explainJoin, joinField } from '../refusals.js';

/**
 * `root`: the page (#join with its two forms, #who, the header's .run-controls and .top-tools, main.layout);
 * `api`: api.js's api; `session`: the Session (a live run is stopped on Leave); `onSignedIn()`: a credential was
 * just kept (ask the server who we are and load the page).
 */
export function mount(root, store, { api, session, onSignedIn }) {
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
    // a download carries the token (a link alone cannot): the file is fetched with it, then saved
    carryToken(root, { say: (text) => say(text, true), onError: (error) => store.emit(EVENTS.problem, { error, atControl: false }) }),
  ];
  return { showJoin, showDashboard, get fresh() { return fresh; }, destroy: () => offs.forEach((off) => off()) };
}

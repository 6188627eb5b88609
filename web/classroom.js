// Who this browser is in class mode, without the page: the credential it keeps (a student's token from
// POST /api/join, or the teacher's from the link `#teacher=<token>` pm1r serve prints), the class code as typed, and
// whose a run is. In solo mode none of it is used. The storage and the address come in, so the node tests use fakes.

export const CREDENTIAL_KEY = 'pm1r-credential';
export const TEACHER_PARAM = 'teacher';
export const CODE_LENGTH = 6;
export const PUSH_USED_KEY = 'pm1r-push-used';

/**
 * The credential kept in `storage` (localStorage: it outlives the tab, as a class outlives a lesson), or null:
 * `{ role: 'student', token, student: {id, name, class_id} }` or `{ role: 'teacher', token }`.
 */
export function loadCredential(storage = globalThis.localStorage) {
  let value = null;
  try { value = JSON.parse(storage.getItem(CREDENTIAL_KEY) ?? 'null'); } catch { value = null; }
  if (!value || typeof value.token !== 'string' || !value.token) return null;
  if (value.role === 'teacher') return { role: 'teacher', token: value.token };
  if (value.role === 'student' && value.student && typeof value.student.id === 'string') {
    return { role: 'student', token: value.token, student: value.student };
  }
  return null;
}

/** Keep `credential` (as loadCredential gives it back) in `storage`. */
export function saveCredential(credential, storage = globalThis.localStorage) {
  storage.setItem(CREDENTIAL_KEY, JSON.stringify(credential));
}

/** Forget the credential ("Leave", or a token the server no longer takes). */
export function forgetCredential(storage = globalThis.localStorage) {
  storage.removeItem(CREDENTIAL_KEY);
}

/**
 * A teacher link's token taken out of the address: when the fragment holds `teacher=<token>` (alone or beside a
 * share state), the token is kept in `storage` as the teacher's credential and the address is rewritten at once
 * without it (history.replaceState: nothing is added to the history, the router never sees it). Returns the token
 * taken, or null when the fragment holds none.
 */
export function takeTeacherLink(location = globalThis.location, history = globalThis.history,
  storage = globalThis.localStorage) {
  const text = String(location.hash ?? '').replace(/^#/, '');
  if (!text) return null;
  const parts = text.split('&');
  const mine = parts.find((p) => p.startsWith(`${TEACHER_PARAM}=`));
  if (mine === undefined) return null;
  let token = '';
  try { token = decodeURIComponent(mine.slice(TEACHER_PARAM.length + 1)).trim(); } catch { token = ''; }
  const rest = parts.filter((p) => !p.startsWith(`${TEACHER_PARAM}=`)).join('&');
  history.replaceState(null, '', `${location.pathname ?? ''}${location.search ?? ''}${rest ? `#${rest}` : ''}`);
  if (!token) return null;
  saveCredential({ role: 'teacher', token }, storage);
  return token;
}

/**
 * A class code as typed: case, spaces and dashes do not matter ("ab3 k7x" is "AB3K7X"). Returns `{ code }` or
 * `{ error }` in words, naming what was typed and what a code is.
 */
export function normalizeCode(typed) {
  const code = String(typed ?? '').toUpperCase().replace(/[\s-]+/g, '');
  if (!code) return { error: `Class code: type the ${CODE_LENGTH} characters your teacher shows.` };
  if (!/^[A-Z0-9]+$/.test(code)) {
    return { error: `Class code "${typed}": only letters and digits (${CODE_LENGTH} of them), no other signs.` };
  }
  if (code.length !== CODE_LENGTH) {
    return { error: `Class code "${code}" has ${code.length} characters; a class code has ${CODE_LENGTH}.` };
  }
  return { code };
}

/** Your name as typed, trimmed; `{ name }` or `{ error }`. */
export function normalizeName(typed) {
  const name = String(typed ?? '').trim().replace(/\s+/g, ' ');
  if (!name) return { error: 'Your name: type the name your teacher will see beside your runs.' };
  return { name };
}

/** The owner a run of this caller has (as the server writes `owner`): 'teacher', 'student:<id>', or null (solo). */
export function ownerOf(me) {
  if (me?.role === 'teacher') return 'teacher';
  if (me?.role === 'student' && me.student?.id) return `student:${me.student.id}`;
  return null;
}

/** Whose a run is, for its history row: the owner's name when it is not the caller's own run, else null. */
export function ownerLabel(run, me) {
  if (!run?.owner || run.owner === ownerOf(me)) return null;
  if (run.owner_name) return run.owner_name;
  return run.owner === 'teacher' ? 'Teacher' : 'another student';
}

/** The name the header shows for the caller: the student's name (and class), "Teacher", or null (solo, anonymous). */
export function displayName(me) {
  if (me?.role === 'teacher') return 'Teacher';
  if (me?.role === 'student' && me.student?.name) return me.student.name;
  return null;
}

/**
 * The class's push this browser has not used yet: `me.class.push` (GET /api/me, a student's) when it names a
 * lesson or a preset and its `at` is not the one kept in `storage` as used; else null. A page uses a push once.
 */
export function pendingPush(me, storage = globalThis.localStorage) {
  const push = me?.role === 'student' ? me.class?.push : null;
  if (!push || typeof push.at !== 'string' || !(push.lesson || push.preset)) return null;
  let used = null;
  try { used = storage.getItem(PUSH_USED_KEY); } catch { used = null; }
  return used === `${me.class.id}@${push.at}` ? null : push;
}

/** Keep `push` of class `classId` as used by this browser (its next Start took it). */
export function markPushUsed(classId, push, storage = globalThis.localStorage) {
  try { storage.setItem(PUSH_USED_KEY, `${classId}@${push.at}`); } catch { /* storage refused: used this page only */ }
}

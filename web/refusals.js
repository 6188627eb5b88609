// A request the server refused in class mode (401, 403, 429), said in words with what to do about it. Pure: the
// error, who asks and the clock come in; notices.js shows the sentence in the page's alert region.

/** Seconds in a Retry-After header (delta-seconds or an HTTP date), or null when there is none or it is unreadable. */
export function retryAfterSeconds(header, now = Date.now()) {
  if (header === null || header === undefined || header === '') return null;
  const text = String(header).trim();
  if (/^\d+$/.test(text)) return Number(text);
  const at = Date.parse(text);
  return Number.isNaN(at) ? null : Math.max(0, Math.ceil((at - now) / 1000));
}

const clock = (ms) => new Date(ms).toLocaleTimeString([], { hour: '2-digit', minute: '2-digit', second: '2-digit',
  hour12: false });

/** "in 30 s (at 10:42:05)", "in 2 min (at ...)": when to try again. */
export function whenAgain(seconds, now = Date.now()) {
  const span = seconds < 90 ? `${seconds} s` : `${Math.ceil(seconds / 60)} min`;
  return `in ${span} (at ${clock(now + seconds * 1000)})`;
}

const sentence = (text) => {
  const t = String(text ?? '').trim();
  if (!t) return '';
  return /[.!?:]$/.test(t) ? t : `${t}.`;
};

/**
 * What to tell the user about an error with `status` (401, 403, 429), `detail` (the server's words) and
 * `retryAfter` (seconds, or null); `role`: 'student', 'teacher' or anything else (no credential); `fresh`: the
 * token was given just now (typed, not kept from before). Returns
 * `{ text, rejoin }` (`rejoin`: the credential is no longer valid, back to the join screen), or null for any other
 * status (said as before).
 */
export function explain({ status, detail, retryAfter = null }, { role = null, now = Date.now(), fresh = false } = {}) {
  const said = sentence(detail);
  if (status === 401) {
    if (role === 'teacher' && fresh) {
      return { rejoin: true, text: 'The server did not accept this teacher token: check it against the one pm1r '
        + 'serve printed (or was given as PM1R_TEACHER_TOKEN), or open the teacher link.' };
    }
    if (role === 'teacher') {
      return { rejoin: true, text: 'The teacher token is no longer valid (the server may have been given a new '
        + 'one): open the teacher link pm1r serve printed again, or type the token on the join screen.' };
    }
    if (role === 'student') {
      return { rejoin: true, text: 'Your class token is no longer valid (the teacher may have removed you or '
        + 'restarted the class): join again with the class code.' };
    }
    return { rejoin: true, text: 'This server runs a class: join it with the class code your teacher shows.' };
  }
  if (status === 403) {
    const what = role === 'teacher' ? 'Reload the page; if it stays, open the teacher link again.'
      : 'Start a run of your own instead, or open one of yours from the history.';
    return { rejoin: false, text: `${said || 'This belongs to someone else.'} ${what}` };
  }
  if (status === 429) {
    if (retryAfter !== null && /try again in \d+ s\.$/i.test(said)) { // the server said when: the clock's time too
      return { rejoin: false, text: `${said.slice(0, -1)} (at ${clock(now + retryAfter * 1000)}).` };
    }
    if (retryAfter === null && /\bstop one\b/i.test(said)) return { rejoin: false, text: said }; // (says what to do)
    const then = retryAfter !== null
      ? `Try again ${whenAgain(retryAfter, now)}.`
      : 'Stop one of your runs or sweeps, or wait for it to end, then try again.';
    return { rejoin: false, text: `${said || 'Too many requests.'} ${then}` };
  }
  return null;
}

/** Why joining a class failed (POST /api/join), in words with what to do. */
export function explainJoin({ status, detail, retryAfter = null }, { now = Date.now() } = {}) {
  if (status === 429) return explain({ status, detail, retryAfter }, { now }).text;
  const said = sentence(detail) || `The server refused to join (HTTP ${status}).`;
  if (status === 422) return `${said} Correct it and join again.`;
  if (status === 404 && !/check it/i.test(said)) {
    return `${said} Check the code with your teacher: it may have been changed, or joining may be closed.`;
  }
  return said; // (a name taken, 409: the server says what to do)
}

/** The join form's field a refusal of POST /api/join is about: 'name' or 'code'. */
export const joinField = (detail) => (/^name\b/.test(String(detail ?? '')) ? 'name' : 'code');

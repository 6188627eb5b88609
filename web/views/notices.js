// What went wrong, in words: an error at the control it names (or under the run controls), the banner while the
// server does not answer (the session asks it again, less often each time, and says 'server-back'), and in class
// mode a refusal (401, 403, 429) with what to do about it (refusals.js).

import { ApiError, NetworkError } from '../api.js';
import { EVENTS } from '../events.js';
import { explain } from '../refusals.js';
import { errorField } from '../scenario.js';

/**
 * `root`: the page (#banner, #run-error); `showError(path, text)`: shows text at a control, false when none
 * matches; `onBack()`: when the server answers again.
 */
export function mount(root, store, { showError, onBack }) {
  const $ = (id) => root.querySelector(`#${id}`);

  function banner(text) {
    $('banner').hidden = !text;
    if (text) $('banner').textContent = text;
  }

  function runError(text, soft = false) {
    const p = $('run-error');
    p.textContent = text;
    p.hidden = false;
    p.classList.toggle('soft', soft);
  }

  /** A request failed; `path`: the control it is about; `atControl`: say it there when a control matches. */
  function problem({ error, path = null, atControl = true }) {
    if (error instanceof NetworkError) {
      banner('The server does not answer. Is pm1r serve running? Retrying…');
      store.emit(EVENTS.serverLost); // (the session watches the server until it is back)
      return;
    }
    const refused = error instanceof ApiError ? explain(error, { role: store.state.me?.role }) : null;
    if (refused) {
      // (a 401 brings the join screen back, which says why: said again here it would speak over that)
      if (!(refused.rejoin && store.state.joining)) runError(refused.text);
      return;
    }
    const detail = error instanceof ApiError ? error.detail : String(error.message ?? error);
    if (!atControl) {
      runError(detail);
      return;
    }
    if (showError(errorField(detail) ?? path, detail)) return;
    runError(detail);
  }

  const offs = [
    store.on(EVENTS.problem, problem),
    store.on(EVENTS.notice, ({ text, soft }) => runError(text, soft)),
    store.on(EVENTS.banner, ({ text }) => banner(text)),
    store.on(EVENTS.serverBack, () => { banner(null); onBack(); }),
    store.on(EVENTS.clearErrors, () => { $('run-error').hidden = true; }),
    store.on(EVENTS.opened, ({ overlay }) => { if (!overlay) $('run-error').hidden = true; }),
  ];
  return { destroy: () => offs.forEach((off) => off()) };
}

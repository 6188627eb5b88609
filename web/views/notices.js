// What went wrong, in words: an error at the control it names (or under the run controls), the banner while the
// server does not answer (asking it again every few seconds), and in class mode a refusal (401, 403, 429) with what
// to do about it (refusals.js).

import { ApiError, NetworkError } from '../api.js';
import { explain } from '../refusals.js';
import { errorField } from '../scenario.js';

const RETRY_MS = 2000;

/**
 * `root`: the page (#banner, #run-error); `showError(path, text)`: shows text at a control, false when none
 * matches; `health()`: resolves once the server answers; `onBack()`: when it answers again.
 */
export function mount(root, store, { showError, health, onBack }) {
  const $ = (id) => root.querySelector(`#${id}`);
  let waiting = null;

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

  function waitForServer() {
    if (waiting) return;
    waiting = setInterval(async () => {
      try {
        await health();
      } catch { return; } // still down
      clearInterval(waiting);
      waiting = null;
      banner(null);
      onBack();
    }, RETRY_MS);
  }

  /** A request failed; `path`: the control it is about; `atControl`: say it there when a control matches. */
  function problem({ error, path = null, atControl = true }) {
    if (error instanceof NetworkError) {
      banner('The server does not answer. Is pm1r serve running? Retrying…');
      waitForServer();
      return;
    }
    const refused = error instanceof ApiError ? explain(error, { role: store.state.me?.role }) : null;
    if (refused) {
      // (a 401 brings the join screen back, which says why: said again here it would speak over that)
      if (!(refused.rejoin && !$('join').hidden)) runError(refused.text);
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
    store.on('problem', problem),
    store.on('notice', ({ text, soft }) => runError(text, soft)),
    store.on('banner', ({ text }) => banner(text)),
    store.on('clear-errors', () => { $('run-error').hidden = true; }),
    store.on('opened', ({ overlay }) => { if (!overlay) $('run-error').hidden = true; }),
  ];
  return { destroy: () => { offs.forEach((off) => off()); clearInterval(waiting); } };
}

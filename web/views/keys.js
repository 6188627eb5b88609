// The keyboard: Space starts, pauses and resumes, Esc stops, R restarts, D switches the disturbance, L the large
// font, ? the help. Keys typed into a text field are the field's, Esc included; Esc in an open dialog closes it.
// The one-letter keys (R, D, L, ?) can be switched off in the help (WCAG 2.1.4: speech input types letters too);
// the choice is kept in this browser, and the help also opens from its button at the foot of the page.

import { listen } from '../dom.js';

const SINGLE_KEYS = 'pm1r-single-keys';

/** Whether the one-letter keys are on in `storage` (on unless switched off; on where storage is refused). */
export function singleKeysOn(storage = globalThis.localStorage) {
  try {
    return storage?.getItem(SINGLE_KEYS) !== 'off';
  } catch {
    return true;
  }
}

/** Keep the one-letter keys `on` or off in `storage` (a browser that refuses storage keeps it for the page). */
export function keepSingleKeys(on, storage = globalThis.localStorage) {
  try {
    storage?.setItem(SINGLE_KEYS, on ? 'on' : 'off');
  } catch { /* private mode: the choice lasts as long as the page */ }
}

/**
 * `root`: the document (the help dialog #shortcuts, its #single-keys setting, its opener #btn-keys); `session`: the
 * Session; `toggleBig()`: the large-font mode on or off; `toggleDisturbance()`: the disturbance on or off (unless
 * a lesson locks it).
 */
export function mount(root, store, { session, toggleBig, toggleDisturbance, storage = globalThis.localStorage }) {
  const $ = (id) => root.getElementById(id);
  const setting = $('single-keys');
  let single = singleKeysOn(storage);
  if (setting) setting.checked = single;
  const help = () => {
    const dlg = $('shortcuts');
    if (dlg.open) dlg.close(); else dlg.showModal();
  };
  const onKey = (e) => {
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    if (store.state.joining) return; // class mode, not joined: no dashboard to steer
    // the teacher's console or the projector in the dashboard's place: no run on screen to steer (L and ? still work)
    if (root.querySelector('main.layout')?.hidden && [' ', 'Escape', 'r', 'R', 'd', 'D'].includes(e.key)) return;
    const t = e.target;
    const typing = t instanceof HTMLElement && (t.isContentEditable || t.tagName === 'TEXTAREA' || t.tagName === 'SELECT'
      || (t.tagName === 'INPUT' && !['range', 'checkbox'].includes(t.type)));
    if (typing) return; // (Esc too: in a field it is the field's, and it does not stop the run)
    if (e.key === 'Escape') {
      // a dialog open (the shortcuts' help) takes Esc to close itself, and the run goes on
      if (store.live && !root.querySelector('dialog[open]')) { e.preventDefault(); session.stop(); }
      return;
    }
    if (e.key === ' ' && !(t instanceof HTMLButtonElement) && !(t instanceof HTMLInputElement)) {
      e.preventDefault();
      if (store.live) session.pauseOrResume(); else session.start();
    } else if (!single) {
      // the one-letter keys are off: a letter is nobody's
    } else if (e.key === 'r' || e.key === 'R') {
      if (store.state.run) session.restart();
    } else if (e.key === 'd' || e.key === 'D') {
      toggleDisturbance();
    } else if (e.key === 'l' || e.key === 'L') {
      toggleBig();
    } else if (e.key === '?') {
      help();
    }
  };
  const offs = [listen(root, 'keydown', onKey)];
  if (setting) offs.push(listen(setting, 'change', () => { single = setting.checked; keepSingleKeys(single, storage); }));
  const opener = $('btn-keys');
  if (opener) offs.push(listen(opener, 'click', help));
  return { destroy: () => offs.forEach((off) => off()) };
}

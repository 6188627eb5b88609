// The keyboard: Space starts, pauses and resumes, Esc stops, R restarts, D switches the disturbance, L the large
// font, ? the help. Keys typed into a text field are the field's, Esc included; Esc in an open dialog closes it.

import { listen } from '../dom.js';

/** `root`: the document; `session`: the Session; `toggleBig()`: the large-font mode on or off. */
export function mount(root, store, { session, toggleBig }) {
  const $ = (id) => root.getElementById(id);
  const onKey = (e) => {
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    if (root.getElementById('join')?.hidden === false) return; // class mode, not joined: no dashboard to steer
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
    } else if (e.key === 'r' || e.key === 'R') {
      if (store.state.run) session.restart();
    } else if (e.key === 'd' || e.key === 'D') {
      const sw = $('dist-switch');
      if (sw.disabled) return; // locked by a lesson
      sw.checked = !sw.checked;
      sw.dispatchEvent(new Event('change'));
    } else if (e.key === 'l' || e.key === 'L') {
      toggleBig();
    } else if (e.key === '?') {
      const dlg = $('shortcuts');
      if (dlg.open) dlg.close(); else dlg.showModal();
    }
  };
  const off = listen(root, 'keydown', onKey);
  return { destroy: off };
}

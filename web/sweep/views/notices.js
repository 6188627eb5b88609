// What went wrong outside the form, in words: the banner at the top of the page (a request that failed, the
// server that does not answer), hidden again once the presets have come.

import { SWEEP_EVENTS } from '../../events.js';

/** `root`: the banner (#banner); `words(err)`: an error in words. */
export function mount(root, store, { words }) {
  const show = (text) => {
    root.textContent = text;
    root.hidden = false;
  };
  const offs = [
    store.on(SWEEP_EVENTS.problem, ({ error, where, text }) => { if (where !== 'form') show(text ?? words(error)); }),
    store.on(SWEEP_EVENTS.presets, () => { root.hidden = true; }),
  ];
  return { destroy: () => offs.forEach((off) => off()) };
}

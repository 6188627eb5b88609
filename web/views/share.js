// The share link: the address follows the preset, the overrides and the pace (the router paces every write: a drag
// or a key held on a slider writes at most once a second, and its last value lands), and the Share button copies it.

import { listen } from '../dom.js';
import { EVENTS } from '../events.js';
import { diffOverrides } from '../scenario.js';

/** `root`: the page (#btn-share, #share-box, #share-url, #share-note); `router`: the Router. */
export function mount(root, store, { router }) {
  const $ = (id) => root.querySelector(`#${id}`);
  const shareOf = (s) => ({ preset: s.presetName, overrides: diffOverrides(s.base, s.scenario), pace: s.pace });

  function follow(_detail, s) {
    if (!s.base || /^#\/(class|spotlight)\b/.test(router.hash)) return; // the console's address is its own
    router.share(shareOf(s));
    $('share-url').value = router.href;
  }

  async function share() {
    router.share(shareOf(store.state));
    $('share-box').hidden = false;
    const input = $('share-url');
    input.value = router.href; // (the address itself may wait a moment for the pacing)
    input.select();
    try {
      await navigator.clipboard.writeText(router.href);
      $('share-note').textContent = 'Copied. Anyone opening it gets this preset with these settings.';
    } catch {
      $('share-note').textContent = 'Copy this link: it reproduces the preset with these settings.';
    }
  }

  const offs = [
    store.on([EVENTS.preset, EVENTS.scenario, EVENTS.pace], follow),
    listen($('btn-share'), 'click', share),
  ];
  return {
    /** The address's share state is what the page shows (a hashchange to it needs no reload). */
    current: () => (store.state.base ? router.constructor.hashOf(shareOf(store.state)) : null),
    destroy: () => offs.forEach((off) => off()),
  };
}

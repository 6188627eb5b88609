// The share link: the address follows the preset, the overrides and the pace (the router paces its writes while a
// slider is dragged and writes at once on its release), and the Share button copies it.

import { listen } from '../dom.js';
import { diffOverrides } from '../scenario.js';

/** `root`: the page (#btn-share, #share-box, #share-url, #share-note); `router`: the Router. */
export function mount(root, store, { router }) {
  const $ = (id) => root.querySelector(`#${id}`);
  const shareOf = (s) => ({ preset: s.presetName, overrides: diffOverrides(s.base, s.scenario), pace: s.pace });

  function follow(detail, s) {
    if (!s.base) return;
    router.share(shareOf(s), { now: !detail.sliding });
    $('share-url').value = location.href;
  }

  async function share() {
    router.share(shareOf(store.state));
    router.flush();
    $('share-box').hidden = false;
    const input = $('share-url');
    input.value = location.href;
    input.select();
    try {
      await navigator.clipboard.writeText(location.href);
      $('share-note').textContent = 'Copied. Anyone opening it gets this preset with these settings.';
    } catch {
      $('share-note').textContent = 'Copy this link: it reproduces the preset with these settings.';
    }
  }

  const offs = [
    store.on(['preset', 'scenario', 'pace'], follow),
    // a slider released: the address has its last value now
    listen(root, 'change', (e) => { if (e.target instanceof HTMLInputElement && e.target.type === 'range') router.flush(); }),
    listen($('btn-share'), 'click', share),
  ];
  return {
    /** The address's share state is what the page shows (a hashchange to it needs no reload). */
    current: () => (store.state.base ? router.constructor.hashOf(shareOf(store.state)) : null),
    destroy: () => offs.forEach((off) => off()),
  };
}

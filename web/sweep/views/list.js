// The sweeps the server keeps: when, which preset, its axes, runs done and status, and Open, which puts one on the
// page (its definition in the form, its progress, its results); refreshed on its button and when a sweep ends.

import { el, listen } from '../../dom.js';
import { SWEEP_EVENTS } from '../../events.js';

/** `root`: the card of the list (#sweep-list, #btn-refresh); `session`: the SweepSession. */
export function mount(root, store, { session }) {
  const list = root.querySelector('#sweep-list');

  function show(_, s) {
    if (!s.list.length) {
      list.replaceChildren(el('p', { className: 'empty', text: 'No sweeps yet.' }));
      return;
    }
    const rows = s.list.map((sw) => el('tr', { 'data-id': sw.id, className: sw.id === s.sweep?.id ? 'open' : null }, [
      el('td', { text: sw.created.replace('T', ' ').slice(0, 19) }),
      el('td', { text: sw.preset ?? sw.name }),
      el('td', { text: sw.axes.map((a) => `${a.path} (${a.values.length})`).join(' × ') || '–' }),
      el('td', { text: `${sw.done}/${sw.total}` }),
      el('td', { text: sw.status }),
      el('td', {}, [el('button', { type: 'button', 'data-open': sw.id, text: 'Open' })]),
    ]));
    list.replaceChildren(el('table', {}, [
      el('thead', {}, [el('tr', {}, ['When', 'Preset', 'Axes', 'Runs', 'Status', ''].map((t) => el('th', { text: t })))]),
      el('tbody', {}, rows),
    ]));
  }

  const offs = [
    listen(root.querySelector('#btn-refresh'), 'click', () => session.refreshList()),
    listen(list, 'click', (e) => {
      const open = e.target instanceof Element ? e.target.closest('button[data-open]') : null;
      if (open) session.open(open.dataset.open);
    }),
    store.on(SWEEP_EVENTS.list, show),
  ];
  return { destroy: () => offs.forEach((off) => off()) };
}

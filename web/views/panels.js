// On narrow screens the controllers and the scenario are two tabs of one panel, under the charts, so that a phone
// shows one long panel at a time instead of both one after the other. On wide screens the tab strip is hidden and
// the two panels are plain sections again (the stylesheet lays them out; this view keeps the ARIA in step). A panel
// comes forward by itself when something in it needs the student (EVENTS.reveal: a field turned invalid, or a
// lesson's control chip pointing at it).

import { listen } from '../dom.js';
import { EVENTS } from '../events.js';

const NARROW = '(max-width: 980px)';

/** `root`: the page (the tab strip .panel-tabs, its [role=tab] buttons, the panels they control, main.layout). */
export function mount(root, store) {
  const layout = root.querySelector('main.layout');
  const strip = root.querySelector('.panel-tabs');
  const tabs = [...strip.querySelectorAll('[role=tab]')];
  const panelOf = (tab) => root.getElementById(tab.getAttribute('aria-controls'));
  const narrow = window.matchMedia(NARROW);

  function select(tab, focus = false) {
    for (const t of tabs) {
      const on = t === tab;
      t.setAttribute('aria-selected', String(on));
      t.tabIndex = on ? 0 : -1;
    }
    layout.dataset.tab = tab.getAttribute('aria-controls');
    if (focus) tab.focus();
  }

  /** Tab panels only while they are shown as tabs: wide, they are sections with their own headings. */
  function roles() {
    for (const tab of tabs) {
      const panel = panelOf(tab);
      if (narrow.matches) {
        panel.setAttribute('role', 'tabpanel');
        panel.setAttribute('aria-labelledby', tab.id);
      } else {
        panel.removeAttribute('role');
        panel.setAttribute('aria-labelledby', panel.dataset.heading);
      }
    }
  }

  /** Bring forward the panel that holds `node` (nothing changes on wide screens, where both are shown). */
  function reveal(node) {
    const tab = node && tabs.find((t) => panelOf(t).contains(node));
    if (tab && layout.dataset.tab !== tab.getAttribute('aria-controls')) select(tab);
  }

  function onKey(e) {
    const i = tabs.indexOf(e.target);
    if (i < 0) return;
    const next = { ArrowRight: i + 1, ArrowLeft: i - 1, Home: 0, End: tabs.length - 1 }[e.key];
    if (next === undefined) return;
    e.preventDefault();
    select(tabs[(next + tabs.length) % tabs.length], true);
  }

  for (const tab of tabs) panelOf(tab).dataset.heading = panelOf(tab).getAttribute('aria-labelledby');
  const offs = [
    ...tabs.map((tab) => listen(tab, 'click', () => select(tab))),
    listen(strip, 'keydown', onKey),
    listen(narrow, 'change', roles),
    store.on(EVENTS.reveal, ({ node }) => reveal(node)),
  ];
  select(tabs[0]);
  roles();
  return { reveal, destroy: () => offs.forEach((off) => off()) };
}

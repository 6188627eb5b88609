// The runs the server keeps (history.js's list): refreshed when a run ends and on its button, the one open and the
// one overlaid marked; Open and Overlay go to the session.

import { listen } from '../dom.js';
import { EVENTS } from '../events.js';
import { History } from '../history.js';

/** `root`: the history card (#history-list, #btn-history); `session`: the Session; `onError(err)`. */
export function mount(root, store, { session, onError }) {
  const history = new History(root.querySelector('#history-list'), {
    onOpen: (id) => session.open(id), onOverlay: (id) => session.overlay(id), onError, me: () => store.state.me });
  const offs = [
    store.on(EVENTS.ended, ({ run }) => history.refresh(run.id)),
    store.on(EVENTS.opened, ({ open, overlay }) => history.mark(open, overlay)),
    listen(root.querySelector('#btn-history'), 'click', () => history.refresh()),
  ];
  return { refresh: () => history.refresh(), destroy: () => offs.forEach((off) => off()) };
}

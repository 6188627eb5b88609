// The four charts of the run on screen (charts.js's Charts over uPlot), their window and follow settings and the
// PNG download; a message in their place when uPlot is not installed.

import { api } from '../api.js';
import { Charts } from '../charts.js';
import { byId, el, listen } from '../dom.js';
import { EVENTS } from '../events.js';
import { loadUPlot } from '../plot.js';

/**
 * `root`: the charts card; `onView(params)`: the charts' width or window changed so much that the stream should be
 * asked anew. Resolves to the view once uPlot is loaded (or is known to be missing).
 */
export async function mount(root, store, { onView = () => {} } = {}) {
  const $ = (id) => root.querySelector(`#${id}`);
  const box = $('charts');
  const uPlot = await loadUPlot();
  if (!uPlot) {
    box.replaceChildren(el('div', { className: 'missing' }, [
      el('strong', { text: 'The charts need uPlot, which is not installed.' }),
      el('p', {}, ['Run ', el('code', { text: 'npm install' }), ' in ', el('code', { text: 'web/' }), ' (or ',
        el('code', { text: 'make run' }), '), then reload this page. Everything else works without it.'])]));
    return { charts: null, destroy() {} };
  }
  const charts = new Charts(box, uPlot, {
    onCursor: (idx) => store.update(EVENTS.cursor, { cursorIdx: idx }),
    onZoom: () => { $('follow').checked = false; },
    onExact: async (run, t0, t1) => {
      try {
        const table = await api.signals(run.id, { t0, t1, lanes: run.lanes.join(',') });
        if (store.state.run !== run) return;
        run.setExact(table);
        store.update(EVENTS.frame, { dirty: true });
      } catch {
        charts.asked = null; // the columns stay drawn; the next redraw asks again
      }
    },
    onView,
  });
  const draw = () => {
    const s = store.state;
    charts.setHidden(s.hidden);
    if (s.run) charts.setRuns([s.run, s.compare], s.chartOptions);
    else if (s.placeholder) charts.setRuns([s.placeholder], s.chartOptions);
  };

  async function png() {
    const blob = await charts.png();
    if (!blob) return;
    const a = el('a', { href: URL.createObjectURL(blob), download: `pm1r-${store.state.run?.id ?? 'charts'}.png` });
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 1000);
  }

  let rebuild = null;
  const offs = [
    store.on([EVENTS.run, EVENTS.preview], draw),
    store.on(EVENTS.hidden, (_, s) => { if (s.run) charts.setHidden(s.hidden); }),
    store.on(EVENTS.paint, () => charts.update()),
    store.on(EVENTS.largeFont, () => {
      clearTimeout(rebuild);
      rebuild = setTimeout(() => charts.rebuild(), 0); // (once the page has its new font size)
    }),
    listen($('window-s'), 'change', (e) => {
      charts.window = Math.max(0.5, Number(e.target.value) || 10);
      charts.checkView();
      store.update(EVENTS.frame, { dirty: true });
    }),
    listen($('follow'), 'change', (e) => {
      charts.follow = e.target.checked;
      if (e.target.checked) charts.userZoom = false;
      store.update(EVENTS.frame, { dirty: true });
    }),
    listen(byId('btn-png'), 'click', png),
  ];
  draw();
  store.update(EVENTS.frame, { dirty: true });
  return {
    charts,
    destroy() {
      offs.forEach((off) => off());
      clearTimeout(rebuild);
      charts.destroy();
    },
  };
}

// The runs the server keeps: newest first, with their status and IAE per lane, to open, to overlay on the one
// open, or to download. In class mode the server lists what the caller may see; a run of someone else's names them.

import { api } from './api.js';
import { laneColor, laneTitle, RUN_FINISHED } from './catalog.js';
import { ownerLabel } from './classroom.js';
import { el } from './dom.js';
import { fmt } from './plot.js';

export class History {
  /**
   * `onOpen(id)` and `onOverlay(id)` when the user asks for it; `onError(err)` when the list cannot load; `me()`:
   * who asks (GET /api/me), so that the runs of others name their owner.
   */
  constructor(root, { onOpen, onOverlay, onError, me = () => null }) {
    this.root = root;
    this.me = me;
    this.onOpen = onOpen;
    this.onOverlay = onOverlay;
    this.onError = onError;
    this.openId = null;
    this.overlayId = null;
  }

  /** Reload the list; with `expect`, retry a few times until that run is listed as finished (the store may lag). */
  async refresh(expect = null, tries = 10) {
    let page;
    try {
      page = await api.runs({ limit: 25 });
    } catch (err) {
      this.onError(err);
      return;
    }
    const runs = page.items.filter((run) => RUN_FINISHED.has(run.status));
    this.render(runs);
    if (expect && tries > 1 && !runs.some((run) => run.id === expect)) {
      setTimeout(() => this.refresh(expect, tries - 1), 300);
    }
  }

  mark(openId, overlayId) {
    this.openId = openId;
    this.overlayId = overlayId;
    for (const tr of this.root.querySelectorAll('tr[data-run]')) {
      tr.classList.toggle('open', tr.dataset.run === openId);
      tr.classList.toggle('overlaid', tr.dataset.run === overlayId);
    }
  }

  render(runs) {
    if (!runs.length) {
      this.root.replaceChildren(el('p', { className: 'empty', text: 'No finished runs yet.' }));
      return;
    }
    const head = el('tr', {}, ['run', 'status', 'when', 't [s]', 'IAE per lane [rad s]'].map((text) => el('th', { scope: 'col', text })));
    head.append(el('th', { scope: 'col' }, [el('span', { className: 'sr', text: 'actions' })]));
    const body = el('tbody', {}, runs.map((run) => this.row(run)));
    this.root.replaceChildren(el('table', { className: 'history' }, [el('thead', {}, [head]), body]));
    this.mark(this.openId, this.overlayId);
  }

  row(run) {
    const when = new Date(run.created).toLocaleTimeString([], { hour: '2-digit', minute: '2-digit', second: '2-digit', hour12: false });
    const chips = Object.entries(run.lanes ?? {}).flatMap(([lane, l], i) => [i ? ' ' : null,
      el('span', { className: 'chip', style: `--lane:${laneColor(lane)}`, text: `${laneTitle(lane)} ${fmt(l.metrics?.iae)}` })]);
    const owner = ownerLabel(run, this.me());
    const open = el('button', { 'data-act': 'open', text: 'Open' });
    const overlay = el('button', { 'data-act': 'overlay', title: 'Draw dashed on top of the open run', text: 'Overlay' });
    open.addEventListener('click', () => this.onOpen(run.id));
    overlay.addEventListener('click', () => this.onOverlay(run.id));
    return el('tr', { 'data-run': run.id }, [
      el('td', {}, [el('strong', { text: run.name }), ' ', el('code', { text: run.id.slice(0, 6) }),
        owner ? ' ' : null, owner ? el('span', { className: 'owner', 'data-owner': run.owner, text: `by ${owner}` }) : null]),
      el('td', {}, [el('span', { className: `badge ${run.status}`, text: run.status })]),
      el('td', { text: when }),
      el('td', { text: fmt(run.t, 3) }),
      el('td', {}, chips),
      el('td', { className: 'actions' }, [open, ' ', overlay, ' ',
        el('a', { href: api.signalsUrl(run.id, 'csv'), download: `${run.id}.csv`, 'data-act': 'csv', text: 'CSV' }), ' ',
        el('a', { href: api.signalsUrl(run.id, 'parquet'), download: `${run.id}.parquet`, text: 'Parquet' })]),
    ]);
  }
}

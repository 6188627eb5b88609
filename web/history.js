// The runs the server keeps: newest first, with their status and IAE per lane, to open, to overlay on the one
// open, or to download.

import { api } from './api.js';
import { LANE_COLORS, LANE_TITLES } from './controls.js';
import { fmt } from './frames.js';

const FINISHED = new Set(['completed', 'stopped', 'failed', 'diverged', 'interrupted']);

export class History {
  /** `onOpen(id)` and `onOverlay(id)` when the user asks for it; `onError(err)` when the list cannot load. */
  constructor(root, { onOpen, onOverlay, onError }) {
    this.root = root;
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
    const runs = page.items.filter((run) => FINISHED.has(run.status));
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
      this.root.innerHTML = '<p class="empty">No finished runs yet.</p>';
      return;
    }
    const table = document.createElement('table');
    table.className = 'history';
    table.innerHTML = '<thead><tr><th scope="col">run</th><th scope="col">status</th><th scope="col">when</th>'
      + '<th scope="col">t [s]</th><th scope="col">IAE per lane [rad s]</th><th scope="col"><span class="sr">actions</span></th></tr></thead>';
    const body = document.createElement('tbody');
    for (const run of runs) {
      const tr = document.createElement('tr');
      tr.dataset.run = run.id;
      const when = new Date(run.created);
      const iae = Object.entries(run.lanes ?? {}).map(([lane, l]) =>
        `<span class="chip" style="--lane:${LANE_COLORS[lane] ?? '#7f7f7f'}">${escapeHtml(LANE_TITLES[lane] ?? lane)} ${fmt(l.metrics?.iae)}</span>`).join(' ');
      tr.innerHTML = `<td><strong>${escapeHtml(run.name)}</strong> <code>${run.id.slice(0, 6)}</code></td>
        <td><span class="badge ${run.status}">${run.status}</span></td>
        <td>${when.toLocaleTimeString([], { hour: '2-digit', minute: '2-digit', second: '2-digit', hour12: false })}</td>
        <td>${fmt(run.t, 3)}</td><td>${iae}</td>
        <td class="actions"><button data-act="open">Open</button> <button data-act="overlay" title="Draw dashed on top of the open run">Overlay</button>
        <a href="${api.signalsUrl(run.id, 'csv')}" download="${run.id}.csv" data-act="csv">CSV</a>
        <a href="${api.signalsUrl(run.id, 'parquet')}" download="${run.id}.parquet">Parquet</a></td>`;
      tr.querySelector('[data-act=open]').addEventListener('click', () => this.onOpen(run.id));
      tr.querySelector('[data-act=overlay]').addEventListener('click', () => this.onOverlay(run.id));
      body.append(tr);
    }
    table.append(body);
    this.root.replaceChildren(table);
    this.mark(this.openId, this.overlayId);
  }
}

export function escapeHtml(text) {
  return String(text ?? '').replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]);
}

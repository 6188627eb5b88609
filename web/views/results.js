// What the run on screen has given so far: the metrics table, the list of changes applied to it, and once it is
// over its downloads and the "Open in Rerun" button.

import { api, token } from '../api.js';
import { el, setText } from '../dom.js';
import { EVENTS } from '../events.js';
import { eventLabel } from '../frames.js';
import { MetricsTable, summaryLine } from '../metrics.js';

/** ``href`` as an absolute http(s) URL, or null (only a page a browser can open gets a button). */
export function webUrl(href, base = document.baseURI) {
  let url = null;
  try { url = href ? new URL(href, base) : null; } catch { url = null; }
  return url && ['http:', 'https:'].includes(url.protocol) ? url.href : null;
}

const LIVE_VIEWER = 'The Rerun viewer this server runs: live runs stream to it as they go';
const FOLLOWED = 'This run in the Rerun viewer, as it goes (its recording as it is written)';
const RECORDED = "This run's recording in the Rerun viewer";

/** The viewer's page (``viewerWeb``, the server's /rerun/) showing the recording at ``recording``. */
export function viewerPage(viewerWeb, recording) {
  const url = new URL(viewerWeb);
  url.searchParams.set('url', recording);
  return url.href;
}

/** `root`: the page's main part (#metrics, #metrics-sub, #event-list, #downloads, #viewing, #btn-rerun in it). */
export function mount(root, store) {
  const $ = (id) => root.querySelector(`#${id}`);
  const table = new MetricsTable($('metrics'));
  const list = $('event-list');
  const downloads = $('downloads');
  const viewing = $('viewing');
  const rerun = $('btn-rerun');
  const summary = $('charts-summary');
  let shownEvents = null; // [run id, count] the list shows
  let summarised = [null, false, 0]; // [run id, finished, when] of the summary line's last update
  let trailing = null; // the update held back by the once-a-second pace, so that the last state is always shown

  /** The charts' text alternative: rewritten when the run or its phase changes, else at most once a second (and
   * once more after the last change, so that metrics arriving just after the run's end are not left out). */
  function summarise(s) {
    const key = [s.run?.id ?? null, s.run?.finished ?? false];
    const now = performance.now();
    const wait = 1000 - (now - summarised[2]);
    if (key[0] === summarised[0] && key[1] === summarised[1] && wait > 0) {
      if (trailing === null) trailing = setTimeout(() => { trailing = null; summarise(store.state); }, wait);
      return;
    }
    summarised = [...key, now];
    setText(summary, summaryLine(s.run, s.hidden));
  }

  function paint(_, s) {
    table.show(s.run ? [s.run, s.compare] : [], s.hidden);
    summarise(s);
    if (!s.run) return;
    $('metrics-sub').hidden = s.run.finished;
    const events = s.run.events;
    if (shownEvents?.[0] === s.run.id && shownEvents[1] === events.length) return;
    shownEvents = [s.run.id, events.length];
    list.dataset.run = s.run.id;
    list.replaceChildren(...events.map((ev, i) => el('li', {}, [el('span', { className: 'num', text: String(i + 1) }),
      ` t = ${ev.t.toFixed(3)} s: ${eventLabel(ev.overrides)}`])));
  }

  /** "Open in Rerun": the viewer `pm1r serve --rerun` runs beside the server, or it showing one recording. */
  function viewer(href, title = LIVE_VIEWER) {
    const url = webUrl(href);
    rerun.hidden = !url;
    rerun.title = title;
    if (url) rerun.href = url;
    else rerun.removeAttribute('href');
  }

  function files(_, s) {
    viewing.hidden = !s.viewing;
    setText(viewing, s.viewing ?? '');
    const run = s.run;
    downloads.hidden = !run?.finished || !run.id;
    if (downloads.hidden) return;
    // A recording and a viewer are offered when the server links them (GET /api/runs/{id} -> links).
    const rrd = s.links?.recording;
    const safe = (href) => new URL(href, document.baseURI).href;
    const id = run.id;
    downloads.replaceChildren(el('span', { text: 'Download this run:' }), ' ',
      el('a', { className: 'button', href: api.signalsUrl(id, 'csv'), download: `${id}.csv`, 'data-act': 'csv', text: 'CSV' }), ' ',
      el('a', { className: 'button', href: api.signalsUrl(id, 'parquet'), download: `${id}.parquet`, 'data-act': 'parquet', text: 'Parquet' }),
      rrd ? ' ' : null,
      rrd ? el('a', { className: 'button', href: safe(rrd), download: `${id}.rrd`, 'data-act': 'rrd',
        title: 'The run as a Rerun recording', text: 'Rerun .rrd' }) : null);
  }

  /** "Open in Rerun" for the run on screen, with the viewer on this server's address (/rerun/): its recording, a
   * live run's followed as it is written. With a token held, the viewer's own fetch could not send it: a click
   * makes a share link of the run (POST /api/runs/{id}/shares) and opens the viewer on that. */
  function forRun(_, s) {
    const run = s.run;
    if (!s.viewerWeb || !run?.id) return;
    if (!run.finished && s.phase !== 'running' && s.phase !== 'paused') return;
    if (run.finished && !s.links?.recording) return;
    const path = run.finished ? s.links.recording : `/api/runs/${run.id}/recording.rrd?follow=true`;
    viewer(viewerPage(s.viewerWeb, new URL(path, document.baseURI).href), run.finished ? RECORDED : FOLLOWED);
    rerun.dataset.run = run.id;
  }

  /** With a token: the click shares the run and opens the viewer on the link (a window opened at once, as the
   * click's own, then sent there: a window opened after the request would be a pop-up the browser blocks). */
  async function shared(event) {
    const id = rerun.dataset.run;
    if (!token() || !id || !store.state.viewerWeb) return;
    event.preventDefault();
    const opened = window.open('about:blank', '_blank');
    try {
      const share = await api.share(id);
      const href = share.viewer_url ?? viewerPage(store.state.viewerWeb, share.url);
      if (opened) opened.location.href = href;
      else window.location.assign(href);
    } catch (err) {
      opened?.close();
      store.emit(EVENTS.problem, { error: err, path: null, atControl: false });
    }
  }
  rerun.addEventListener('click', shared);

  const offs = [
    store.on(EVENTS.paint, paint),
    store.on([EVENTS.run, EVENTS.links, EVENTS.phase], files),
    store.on([EVENTS.run, EVENTS.links, EVENTS.phase], forRun),
    store.on(EVENTS.viewer, ({ href }) => { delete rerun.dataset.run; viewer(href); }),
    () => rerun.removeEventListener('click', shared),
  ];
  table.show([]);
  return {
    destroy() {
      offs.forEach((off) => off());
      clearTimeout(trailing);
      trailing = null;
    },
  };
}

// The sweep's progress: its status, runs done of the total, the rate and the time left, the server's message, and
// the same in a sentence for screen readers (said on change, at most every few seconds); once it is over, the
// links to its table of results.

import { announcer } from '../../announce.js';
import { apiUrl } from '../../api.js';
import { el } from '../../dom.js';
import { SWEEP_EVENTS } from '../../events.js';
import { progressOf } from '../spec.js';

export const SAY_EVERY_MS = 5000; // the progress, spoken: on change, at most this often

/** `root`: the progress card (#sweep-status, #status-text, #done, #total, #bar, #rate, #eta, #sweep-message, #sweep-said, #downloads). */
export function mount(root, store) {
  const $ = (id) => root.querySelector(`#${id}`);
  const said = announcer($('sweep-said'), { everyMs: SAY_EVERY_MS });

  function show(_, s) {
    const p = progressOf(s.sweep);
    $('sweep-status').dataset.status = p.status;
    $('status-text').textContent = p.status;
    $('done').textContent = p.done;
    $('total').textContent = p.total;
    $('bar').max = p.max;
    $('bar').value = p.value;
    $('rate').textContent = p.rate;
    $('eta').textContent = p.eta;
    $('sweep-message').textContent = p.message;
    said.say(p.said);
  }

  function downloads({ sweep }) {
    const box = $('downloads');
    // a completed sweep has results; so has one cancelled (or interrupted) after some runs: those runs
    box.hidden = !sweep.links?.results;
    if (box.hidden) return;
    box.replaceChildren(el('span', { text: 'Table:' }), ...['csv', 'parquet', 'json'].map((format) =>
      el('a', { className: 'button', href: apiUrl(`sweeps/${sweep.id}/results`, { format }).href, text: format.toUpperCase(),
        download: format === 'json' ? null : `sweep-${sweep.id}.${format}` })));
  }

  const offs = [store.on(SWEEP_EVENTS.sweep, show), store.on(SWEEP_EVENTS.finished, downloads)];
  return {
    destroy() {
      offs.forEach((off) => off());
      said.destroy();
    },
  };
}

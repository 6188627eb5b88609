// The sweep page's composition root (sweep.html): it makes the store and the session (sweep/session.js), mounts the
// views on their parts of the page, loads the presets, and opens the sweep the address names. The parts do the
// work; this file only joins them.
//
// Define a sweep (base preset, axes in the syntax of `pm1r sweep --axis`, Monte Carlo spreads), start it through
// POST /api/sweeps, follow its progress, and draw one metric per configuration for every lane side by side: a heat
// map for two axes, a line for one. A click on a configuration opens it in the live view, whose URL carries the
// preset and the overrides (scenario.js's share link).

import { ApiError, NetworkError, onTokenRefused, request } from '../api.js';
import { forgetCredential, loadCredential } from '../classroom.js';
import { carryToken } from '../downloads.js';
import { SWEEP_EVENTS } from '../events.js';
import { explain } from '../refusals.js';
import { pageAddress } from '../router.js';
import { expose } from '../testapi.js';
import { SweepSession, sweepApi } from './session.js';
import { sweepOfHash } from './spec.js';
import { sweepStore } from './store.js';
import * as formView from './views/form.js';
import * as listView from './views/list.js';
import * as noticesView from './views/notices.js';
import * as progressView from './views/progress.js';
import * as resultsView from './views/results.js';

const $ = (id) => document.getElementById(id);
const store = sweepStore();
const session = new SweepSession(store, { api: sweepApi(request), address: pageAddress() });

let refusedRole = null; // the role of a token the server no longer took (it is forgotten at once)
/** An error in words; in class mode a refusal (401, 403, 429) with what to do (refusals.js). */
function words(err) {
  const refused = err instanceof ApiError ? explain(err, { role: loadCredential()?.role ?? refusedRole }) : null;
  if (refused?.rejoin) return `${refused.text} (The join screen is on the Live view.)`;
  return refused ? refused.text : err.message;
}

// (one screen: the views go with the page)
noticesView.mount($('banner'), store, { words });
formView.mount($('define'), store, { session, words });
progressView.mount($('progress-card'), store);
resultsView.mount($('results'), store, { session, open: (url) => location.assign(url),
  onDrawn: (n) => { document.body.dataset.drawn = String(n); } });
listView.mount($('past'), store, { session });

// class mode: a token the server no longer takes is forgotten (the Live view asks to join again); downloads carry
// the token
onTokenRefused(() => { refusedRole = loadCredential()?.role ?? refusedRole; forgetCredential(); });
carryToken(document, { onError: (err) => store.emit(SWEEP_EVENTS.problem, { error: err, where: 'page' }) });

async function boot() {
  try {
    await session.loadPresets();
  } catch (err) {
    store.emit(SWEEP_EVENTS.problem, { error: err, where: 'page',
      text: err instanceof NetworkError ? `${err.message}; reload the page once the server is up.` : words(err) });
  }
  const wanted = sweepOfHash(location.hash);
  if (wanted) await session.open(wanted);
  await session.refreshList();
  document.body.dataset.ready = '1';
}

expose('pm1rSweep', { sweep: () => store.state.sweep });

boot();

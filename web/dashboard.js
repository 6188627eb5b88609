// The live dashboard as one screen: every view of index.html mounted on its part of the page, and destroyed
// together (screens.js). What the views need from the rest of the page comes in `deps`; they talk to each other
// through the store only.

import * as armsView from './views/arms.js';
import * as chartsView from './views/charts.js';
import * as classroomView from './views/classroom.js';
import * as historyView from './views/history.js';
import * as identifyView from './views/identify.js';
import * as keysView from './views/keys.js';
import * as noticesView from './views/notices.js';
import * as panelsView from './views/panels.js';
import * as resultsView from './views/results.js';
import * as rigView from './views/rig.js';
import * as runbarView from './views/runbar.js';
import * as scenarioView from './views/scenario.js';
import * as shareView from './views/share.js';
import * as tuneView from './views/tune.js';
import { group } from './screens.js';

/**
 * Mount the dashboard's views on `doc` (index.html). `deps`: `api`, `session`, `editor`, `router`; `failed(error,
 * path, atControl)`: say a request failed; `onBack()`: the server answers again; `onSignedIn()`: a credential was
 * just kept; `applyPush(push)`: load a class's push (its lesson or preset); `toggleBig()`: the large-font mode; `onView()`: the charts want the stream asked anew. Returns the
 * group (screens.js) whose `views` are the views by name (`charts` a promise: it waits for uPlot).
 */
export function mountDashboard(doc, store, { api, session, editor, router, failed, onBack, onSignedIn, applyPush, toggleBig,
  onView }) {
  const $ = (id) => doc.getElementById(id);
  const views = {};
  views.scenario = scenarioView.mount(doc.querySelector('main.layout'), store,
    { editor, session, onError: (err, path) => failed(err, path, true) });
  views.runbar = runbarView.mount(doc.querySelector('.run-controls'), store, { session });
  views.panels = panelsView.mount(doc, store);
  views.arms = armsView.mount($('arms'), store);
  views.results = resultsView.mount(doc.body, store);
  views.notices = noticesView.mount(doc.body, store, { showError: views.scenario.showError, onBack });
  views.classroom = classroomView.mount(doc, store, { api, session, onSignedIn, applyPush });
  views.share = shareView.mount(doc, store, { router });
  views.keys = keysView.mount(doc, store, { session, toggleBig, toggleDisturbance: () => views.scenario.toggleDisturbance() });
  views.charts = chartsView.mount(doc.querySelector('.charts-card'), store, { onView });
  views.history = historyView.mount($('history'), store, { session, onError: failed });
  views.identify = identifyView.mount(doc, store, { api, editor });
  views.tune = tuneView.mount(doc, store, { api, editor });
  views.rig = rigView.mount(doc, store, { api });
  return group(views);
}

// The page state the browser tests (tests/web/*.py) read, declared in one place: `window.pm1r` on the dashboard
// and `window.pm1rSweep` on the sweep page. Read-only getters over whatever holds the state, so the modules behind
// them can change without the tests changing. Exactly these names, no more:
//
// window.pm1r
//   phase       'idle' | 'starting' | 'running' | 'paused' | 'finished'
//   run         the RunData on screen (frames.js), or null; compare: the one overlaid (dashed), or null
//   presetName  the preset loaded; base: its scenario as the server gave it; scenario: what the controls show
//   dirty       true while something waits to be drawn at the next animation frame
//   plots()     the live charts' uPlot instances, in the order drawn (output, voltage, error, disturbance)
//   lesson      the lesson open, or null
//   analysis    the Analysis panel (analysis.js: drawn, data, seq, answered)
//   getPath     scenario.js's getPath(object, 'dotted.path')
// window.pm1rSweep
//   sweep       the sweep on screen, as GET /api/sweeps/{id} gives it, or null
// (test_dashboard.py checks that these are exactly the names the tests read.)

/** Define `window[name]` with read-only getters `getters` (name -> () => value) and plain values `values`. */
export function expose(name, getters, values = {}) {
  const api = { ...values };
  for (const [key, get] of Object.entries(getters)) Object.defineProperty(api, key, { get, enumerable: true });
  Object.defineProperty(globalThis, name, { value: Object.freeze(api), configurable: true });
  return api;
}

// The sweep page's state, every field declared here, in the dashboard's Store (store.js) with the sweep page's own
// event names (events.js's SWEEP_EVENTS). No DOM: the node tests use it.

import { SWEEP_EVENTS } from '../events.js';
import { Store } from '../store.js';

/** Every field the sweep page keeps, with its value before anything is loaded. */
export function initialState() {
  return {
    presets: [], // GET /api/presets
    sweep: null, // the sweep on screen, as GET /api/sweeps/{id} gives it
    grid: null, // its grid for the chosen metric (GET /api/sweeps/{id}/grid)
    metric: 'iae', // the metric drawn
    list: null, // the sweeps the server keeps (GET /api/sweeps -> items), null until asked
  };
}

/** A store of the sweep page's state that knows the sweep page's event names. */
export const sweepStore = (state = initialState()) => new Store(state, SWEEP_EVENTS);

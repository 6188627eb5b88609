// The dashboard's state in one object, every field declared here, and an EventTarget that names each update: a
// view listens to the names it draws (events.js's EVENTS.phase, .run, .frame, ...) and nothing else. No DOM: the
// node tests use it.

import { EVENTS } from './events.js';

/** Every field the dashboard keeps, with its value before anything is loaded. */
export function initialState() {
  return {
    me: null, // GET /api/me: { mode: 'solo' | 'class', role, student, class }; null until it answers
    presets: [], // GET /api/presets
    limits: { max_realtime_factor: 1000 }, // GET /api/health -> limits
    presetName: null,
    base: null, // the preset's scenario, as the server gave it
    scenario: null, // what the controls show, sent as the preset plus overrides
    laneStore: {}, // every lane's settings, also of lanes switched off
    demoLanes: null, // the demo's lanes: where a lane the preset lacks starts from
    pace: '1', // '1' | '2' | '5' | 'max'
    rigs: [], // GET /api/rigs: { address, busy, run } of each rig this server may drive
    rig: null, // the next run's lane against a rig, { lane, address }, or null
    phase: 'idle', // idle | starting | running | paused | finished
    run: null, // RunData of the run on screen
    compare: null, // RunData drawn dashed beside it
    placeholder: null, // the empty RunData drawn before the first run
    chartOptions: {}, // { controllers, uMax, showTrue } of the run (or preview) on screen
    armOptions: {}, // { controllers, toLink } of the run on screen
    links: null, // the run's links (recording, viewer) as the server gave them
    waiting: null, // why the run on screen is queued: { reason, seconds, at } (at: when the page was told)
    hidden: new Set(), // lanes of the run on screen switched off: not drawn, not in the table
    laneNotes: {}, // lane -> a line under its title about switching it during a run
    viewerWeb: null, // that viewer's page, without a recording named (health.rerun.web)
    viewing: null, // the line above the charts about a run opened from the history, or null
    cursorIdx: null, // the sample under the charts' cursor
    analysis: null, // POST /api/analysis's answer drawn in the Analysis panel, or null
    lessons: null, // GET /api/lessons: { items, refused }, once the list was asked for
    lesson: null, // the lesson open (GET /api/lessons/{id}), or null
    lessonControls: null, // the paths the open lesson lets the student move (the editor refuses others), or null
    lessonProgress: {}, // lesson id -> { opened, passed, hints, solution, step }: this browser's, with the server's in class mode
    lessonResult: null, // the last check of the run on screen against the open lesson's goal
    joining: false, // the join screen is shown instead of the dashboard (class mode, not signed in)
    dirty: false, // something waits to be drawn at the next animation frame
  };
}

export const live = (phase) => phase === 'running' || phase === 'paused';

export class Store extends EventTarget {
  /** `state`: every field, declared; `names`: the event names it knows (a frozen table such as events.js's). */
  constructor(state = initialState(), names = EVENTS) {
    super();
    this.state = state;
    this.names = new Set(Object.values(names));
  }

  /** `name` itself, or an error naming it when it is not declared. */
  known(name) {
    if (!this.names.has(name)) throw new Error(`store: no event ${JSON.stringify(name)} (declare it in events.js)`);
    return name;
  }

  /**
   * Change `fields` (each must be declared in the state) and tell the listeners of `name`, with the fields and
   * `about` (what the change was: a path, ...) as the event's detail.
   */
  update(name, fields = {}, about = {}) {
    this.known(name);
    for (const key of Object.keys(fields)) {
      if (!(key in this.state)) throw new Error(`store: no field ${key} (declare it in initialState)`);
    }
    Object.assign(this.state, fields);
    this.emit(name, { ...fields, ...about });
  }

  /** Tell the listeners of `name`, with `detail`, without changing the state (errors, notices). */
  emit(name, detail = {}) {
    this.known(name);
    this.dispatchEvent(new CustomEvent(name, { detail }));
  }

  /** Call `fn(detail, state)` on every update named `name` (or any of `names`); returns the unsubscribe. */
  on(names, fn) {
    const list = [names].flat().map((name) => this.known(name));
    const handler = (event) => fn(event.detail, this.state, event.type);
    for (const name of list) this.addEventListener(name, handler);
    return () => { for (const name of list) this.removeEventListener(name, handler); };
  }

  get live() {
    return live(this.state.phase);
  }
}

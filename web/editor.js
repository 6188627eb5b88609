// The scenario being edited, without the page: a preset loaded (with the overrides of a shared link), the lanes a
// preset lacks filled from the demo, a control changed (and sent to the live run when it has that lane), a lane
// switched on or off (hidden from the run on screen, or noted to join at the next start). No DOM.

import { LANES, laneTitle } from './catalog.js';
import { EVENTS } from './events.js';
import { RunData } from './frames.js';
import { drawOptions } from './session.js';
import { applyOverrides, clone, setPath } from './scenario.js';
import { live } from './store.js';

/** Whether the field at `path` may be moved under a lesson that allows `controls` (a control or inside one). */
export function allowed(controls, path) {
  return controls.some((c) => path === c || path.startsWith(`${c}.`));
}

export class Editor {
  /** `store`: the Store; `session`: the Session (its queue of changes); `api`: api.js's api (or a fake). */
  constructor(store, session, { api }) {
    this.store = store;
    this.session = session;
    this.api = api;
  }

  get state() {
    return this.store.state;
  }

  /** Whether the open lesson (the store's `lessonControls`) lets the student move `path`; true without a lesson. */
  permits(path) {
    const controls = this.state.lessonControls;
    return !controls || allowed(controls, path);
  }

  /** Load a preset into the controls, with the overrides of a shared link on top (refused while a lesson locks it). */
  async loadPreset(name, overrides = {}) {
    if (!this.permits('preset')) throw new Error(`the preset is locked by the lesson: leave the lesson to load ${name}`);
    const s = this.state;
    const [base, demo] = await Promise.all([this.api.preset(name),
      s.demoLanes ? null : this.api.preset('demo').catch(() => null)]);
    const demoLanes = demo ? demo.lanes : s.demoLanes;
    const scenario = applyOverrides(base, overrides);
    // Lanes the preset lacks start from the demo's settings, with the preset's own gains where it has them.
    const first = Object.values(base.lanes)[0] ?? {};
    const laneStore = {};
    for (const lane of LANES) {
      const fallback = clone(demoLanes?.[lane] ?? { controller: lane });
      laneStore[lane] = clone(scenario.lanes[lane] ?? base.lanes[lane])
        ?? { ...fallback, kp: first.kp ?? fallback.kp, kd: first.kd ?? fallback.kd };
    }
    this.store.update(EVENTS.preset, { presetName: name, base, scenario, laneStore, demoLanes });
    this.preview();
  }

  /** Before the first run: empty charts and arms at rest for the lanes switched on, so the page shows what is coming. */
  preview() {
    const sc = this.state.scenario;
    if (this.state.run || !sc) return;
    const placeholder = new RunData({ lanes: Object.keys(sc.lanes ?? {}), duration: sc.duration, ts: sc.ts });
    const { chartOptions, armOptions } = drawOptions(sc, { noiseShowsTrue: false });
    this.store.update(EVENTS.preview, { placeholder, chartOptions, armOptions: { controllers: armOptions.controllers } });
  }

  /**
   * The user set `path` to `value`. The live run gets the change when it has the lane, also one hidden on the page
   * (it still computes it); a lane switched off keeps its settings aside until it is switched on again.
   * `sliding`: the change comes from a slider being dragged (the share link follows it at a slower pace);
   * `applied`: it comes from elsewhere than its control (a tune's best, a fitted plant): the controls are drawn
   * again to show it. Returns false, and changes nothing, when the open lesson locks `path`.
   */
  change(path, value, { sliding = false, applied = false } = {}) {
    if (!this.permits(path)) return false;
    const s = this.state;
    const parts = path.split('.');
    let patch = live(s.phase) && Boolean(s.run);
    const fields = {};
    if (parts[0] === 'lanes') {
      const lane = parts[1];
      const laneStore = { ...s.laneStore, [lane]: setPath(s.laneStore[lane], parts.slice(2).join('.'), value) };
      patch = patch && s.run.lanes.includes(lane);
      if (!s.scenario.lanes?.[lane]) {
        if (patch) this.session.queuePatch({ [path]: value });
        this.store.update(EVENTS.laneSettings, { laneStore }, { path });
        return true;
      }
      fields.laneStore = laneStore;
    }
    // The change is queued first: nothing the page does after it (the share link) can keep it from the run.
    if (patch) this.session.queuePatch({ [path]: value });
    fields.scenario = setPath(s.scenario, path, value);
    this.store.update(EVENTS.scenario, fields, { path, sliding, rebuild: applied || /\.extra$/.test(path) });
    return true;
  }

  /**
   * A lane switched on or off. The next run has exactly the lanes switched on; the run on screen hides a lane
   * switched off at once and shows it again when it is switched back on. A running run cannot add a lane, so a
   * lane it lacks says that it joins at the next start. Returns false, and changes nothing, when the open lesson
   * locks the lane.
   */
  lane(lane, on) {
    if (!this.permits(`lanes.${lane}`)) return false;
    const s = this.state;
    const scenario = setPath(s.scenario, `lanes.${lane}`, on ? s.laneStore[lane] : null);
    const { run, compare } = s;
    const inRun = Boolean(run && (run.lanes.includes(lane) || compare?.lanes.includes(lane)));
    const hidden = new Set(s.hidden);
    if (on) hidden.delete(lane);
    else if (inRun) hidden.add(lane);
    const laneNotes = { ...s.laneNotes };
    delete laneNotes[lane];
    const name = laneTitle(lane);
    if (run && live(s.phase)) {
      if (on && !inRun) {
        laneNotes[lane] = `${name} was not in this run when it started, and a running run cannot add a lane: `
          + `press Restart (R) to run it with ${name}.`;
      } else if (!on && inRun) {
        laneNotes[lane] = `Hidden: the run goes on computing ${name}; Restart (R) runs without it.`;
      }
    }
    this.store.update(EVENTS.scenario, { scenario }, { path: `lanes.${lane}`, sliding: false, rebuild: false });
    this.store.update(EVENTS.hidden, { hidden, laneNotes, dirty: true });
    if (!run) this.preview();
    return true;
  }
}

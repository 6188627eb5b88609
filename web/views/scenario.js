// The scenario panel and the lane cards (controls.js's Controls): the preset and its notes, the pace, every
// control showing the scenario in the store, a line under each lane's title (diverged, hidden, joins at the next
// start), and an error at the control it is about. A field that turns invalid asks for its panel to come forward
// (EVENTS.reveal: on a phone the panels are tabs, views/panels.js).

import { LANES, laneTitle } from '../catalog.js';
import { Controls } from '../controls.js';
import { el, listen } from '../dom.js';
import { EVENTS } from '../events.js';
import { presetNote } from '../learn.js';
import { fmt } from '../plot.js';
import { live } from '../store.js';

const PACES = ['1', '2', '5', 'max'];

/** A valid pace of the select from a shared link's value (else real time). */
export const paceOf = (value) => (PACES.includes(String(value)) ? String(value) : '1');

/** The line under each lane's title for the run on screen. */
export function laneLines({ run, phase, laneNotes }) {
  const lines = {};
  for (const lane of LANES) {
    const st = run?.laneStatus?.[lane];
    const note = live(phase) ? laneNotes[lane] : '';
    if (st?.status === 'diverged') {
      const others = run.lanes.filter((l) => l !== lane && run.laneStatus?.[l]?.status !== 'diverged');
      const going = others.length && !run.finished
        ? ` ${others.map(laneTitle).join(' and ')} carr${others.length > 1 ? 'y' : 'ies'} on.` : '';
      lines[lane] = { bad: true, text: `${laneTitle(lane)} diverged at t = ${fmt(st.diverged_at, 3)} s: its state went `
        + `non-finite. Lower the gains or the bandwidth.${going}${note ? ` ${note}` : ''}` };
    } else {
      lines[lane] = { bad: false, text: note ?? '' };
    }
  }
  return lines;
}

/** `root`: the page's layout (the sidebar and the controllers' card); `editor`, `session`: what edits go to. */
export function mount(root, store, { editor, session, onError }) {
  const $ = (id) => root.querySelector(`#${id}`);
  const controls = new Controls(root, {
    onChange: (path, value, how = {}) => editor.change(path, value, how),
    onLane: (lane, on) => editor.lane(lane, on),
  });

  function presets(_, s) {
    $('preset').replaceChildren(...s.presets.map((p) => new Option(p.name, p.name)));
  }

  function preset(_, s) {
    $('preset').value = s.presetName;
    const summary = s.presets.find((p) => p.name === s.presetName);
    $('preset-description').textContent = summary?.description ?? s.base.description ?? '';
    $('preset-hint').replaceChildren(el('strong', { text: 'What to look for:' }), ` ${presetNote(s.presetName)}`);
    controls.clearErrors();
    controls.show(s.scenario, s.laneStore);
  }

  function edited({ path, rebuild }, s) {
    controls.clearError(path);
    if (/^lanes\.[^.]+$/.test(path)) controls.clearError('lanes');
    if (rebuild) controls.show(s.scenario, s.laneStore); // a term added or removed
    else controls.refreshUnits(s.scenario);
  }

  function lanes(_, s) {
    for (const [lane, { text, bad }] of Object.entries(laneLines(s))) controls.laneStatus(lane, text, bad);
  }

  /** The field of `path` (its row, with the label, the control and the error box), or null. */
  const fieldOf = (path) => root.querySelector(`.field[data-path="${CSS.escape(path)}"]`);

  // however a field turns invalid (a value the server refused, a lesson), its panel is asked to come forward
  const invalid = new MutationObserver((records) => {
    const turned = records.find((r) => r.target.getAttribute('aria-invalid') === 'true');
    if (turned) store.emit(EVENTS.reveal, { node: turned.target });
  });
  invalid.observe(root, { subtree: true, attributeFilter: ['aria-invalid'] });

  const offs = [
    store.on(EVENTS.presets, presets),
    store.on(EVENTS.preset, preset),
    store.on(EVENTS.scenario, edited),
    store.on(EVENTS.laneSettings, ({ path }) => controls.clearError(path)),
    store.on(EVENTS.pace, (_, s) => { $('pace').value = s.pace; }),
    store.on(EVENTS.phase, (_, s) => controls.setRunning(['running', 'paused', 'starting'].includes(s.phase))),
    store.on([EVENTS.run, EVENTS.hidden, EVENTS.phase], lanes),
    store.on(EVENTS.paint, (_, s) => { if (s.run && !s.run.finished) lanes(_, s); }),
    store.on(EVENTS.clearErrors, () => controls.clearErrors()),
    listen($('preset'), 'change', async (e) => {
      try { await editor.loadPreset(e.target.value); } catch (err) { onError(err, 'preset'); }
    }),
    listen($('pace'), 'change', (e) => session.pace(e.target.value)),
  ];
  return {
    /** Show `message` at the control of `path`; false when there is none. */
    showError: (path, message) => controls.showError(path, message),
    fieldOf,
    /** The disturbance switched on or off, as its switch does (not while a lesson locks it). */
    toggleDisturbance() {
      const sw = $('dist-switch');
      if (!sw || sw.disabled) return;
      sw.checked = !sw.checked;
      sw.dispatchEvent(new Event('change'));
    },
    destroy() {
      offs.forEach((off) => off());
      invalid.disconnect();
      controls.destroy();
    },
  };
}

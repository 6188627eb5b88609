// The scenario panel and the lane cards: every control is bound to one dotted path of the scenario (the server's
// override syntax), shows its unit and a one-line explanation, and shows the server's error about it in words.

import { DIST_UNITS, LANE_COLORS, LANE_SUBTITLES, LANE_TEXT_COLORS, LANE_TITLES, LANES } from './catalog.js';
import { el, setText } from './dom.js';
import { fromPos, LANE_PARAMS, MAX_TERMS, NEW_TERM, POS, SCENARIO_FIELDS, TERM_KEYS, termField, toPos, valueText } from './fields.js';
import { getPath } from './scenario.js';


const idOf = (path) => `f-${path.replace(/[^\w]+/g, '-')}`;

export class Controls {
  /**
   * `onChange(path, value)` on every edit by the user (a term added or removed: the whole `<section>.extra`
   * list); `onLane(lane, on)` when a lane is switched.
   */
  constructor(root, { onChange, onLane }) {
    this.$ = (id) => root.querySelector(`#${id}`);
    this.root = root;
    this.onChange = onChange;
    this.onLane = onLane;
    this.fields = new Map(); // path -> {f, row, update(value)}
    this.scenario = null;
    for (const [section, fields] of Object.entries(SCENARIO_FIELDS)) {
      const root = this.$(`${section}-fields`);
      for (const f of fields) root.append(this.field(f.path, f));
    }
    this.terms = {};
    for (const section of Object.keys(TERM_KEYS)) {
      const list = el('div', { className: 'terms', 'data-path': `${section}.extra` }, [
        el('p', { className: 'error', role: 'alert', hidden: true })]);
      const add = el('button', { type: 'button', className: 'add-term', text: `+ add a ${section} term`,
        title: `Add a term to the ${section}: they are summed` });
      add.addEventListener('click', () => {
        const extra = [...(this.scenario?.[section]?.extra ?? []), { ...NEW_TERM[section] }];
        this.onChange(`${section}.extra`, extra);
      });
      this.$(`${section}-fields`).append(list, add);
      this.terms[section] = { list, add, count: -1 };
    }
    this.buildSwitch();
    this.buildLanes();
  }

  /** Take away every control this made (their listeners go with them). */
  destroy() {
    for (const section of Object.keys(SCENARIO_FIELDS)) this.$(`${section}-fields`)?.replaceChildren();
    for (const section of Object.keys(TERM_KEYS)) this.$(`${section}-fields`)?.replaceChildren();
    this.$('disturbance-switch')?.replaceChildren();
    this.$('lane-cards')?.replaceChildren();
    this.fields.clear();
  }

  buildSwitch() {
    const root = this.$('disturbance-switch');
    const input = el('input', { type: 'checkbox', id: 'dist-switch', role: 'switch', 'aria-describedby': 'dist-switch-help' });
    const row = el('div', { className: 'field big-switch', 'data-path': 'disturbance.enabled' }, [
      el('label', { for: 'dist-switch', className: 'switch' }, [input, el('span', { className: 'track', 'aria-hidden': 'true' }),
        el('span', { className: 'switch-text' }, [el('strong', { text: 'Disturbance' }), el('span', { className: 'state', text: 'on' })])]),
      el('p', { className: 'help', id: 'dist-switch-help', text: 'Hits the running system now (key D).' }),
      el('p', { className: 'error', role: 'alert', hidden: true }),
    ]);
    input.addEventListener('change', () => {
      row.querySelector('.state').textContent = input.checked ? 'on' : 'off';
      this.onChange('disturbance.enabled', input.checked);
    });
    this.fields.set('disturbance.enabled', { row, update: (v) => {
      input.checked = Boolean(v);
      row.querySelector('.state').textContent = input.checked ? 'on' : 'off';
    } });
    root.append(row);
  }

  buildLanes() {
    const root = this.$('lane-cards');
    for (const lane of LANES) {
      const toggle = el('input', { type: 'checkbox', id: `lane-${lane}`, 'aria-describedby': `lane-${lane}-sub` });
      const body = el('div', { className: 'lane-body' });
      for (const p of LANE_PARAMS[lane]) body.append(this.field(`lanes.${lane}.${p.key}`, p));
      const card = el('div', { className: `lane-card lane-${lane}`, 'data-path': `lanes.${lane}`, style: `--lane: ${LANE_COLORS[lane]}; --lane-text: ${LANE_TEXT_COLORS[lane]}` }, [
        el('div', { className: 'lane-head' }, [
          el('label', { for: `lane-${lane}`, className: 'lane-toggle' }, [toggle, el('strong', { text: LANE_TITLES[lane] })]),
          el('p', { className: 'lane-sub', id: `lane-${lane}-sub`, text: LANE_SUBTITLES[lane] }),
        ]),
        el('p', { className: 'error', role: 'alert', hidden: true }),
        el('p', { className: 'lane-status', hidden: true }),
        body,
      ]);
      toggle.addEventListener('change', () => {
        card.classList.toggle('off', !toggle.checked);
        this.onLane(lane, toggle.checked);
      });
      root.append(card);
    }
  }

  /** One labelled control row: slider + number, or a select, bound to `path`. */
  field(path, f) {
    const id = idOf(path);
    const helpId = `${id}-help`;
    const label = el('label', { for: id }, [el('span', { className: 'sym', text: f.label }),
      f.name ? el('span', { className: 'name', text: ` ${f.name}` }) : null]);
    const unit = el('span', { className: 'unit', text: f.unit ?? '' });
    const row = el('div', { className: 'field', 'data-path': path });
    let update;
    let say = null;
    if (f.kind === 'select') {
      const select = el('select', { id, 'aria-describedby': helpId },
        f.options.map(([value, text]) => el('option', { value, text })));
      select.addEventListener('change', () => this.onChange(path, select.value));
      update = (v) => { select.value = v ?? ''; };
      row.append(label, el('div', { className: 'inputs' }, [select]));
    } else {
      const range = el('input', { type: 'range', min: 0, max: POS, step: 1, 'aria-label': `${f.label} ${f.name ?? ''} slider`.trim(),
        'aria-describedby': helpId });
      const number = el('input', { type: 'number', id, step: f.int ? 1 : 'any', inputmode: 'decimal', 'aria-describedby': helpId });
      // the slider says its value with the unit shown beside it ("149 rad/s"), not its 0..POS position
      say = (v) => range.setAttribute('aria-valuetext', valueText(v, unit.textContent));
      range.addEventListener('input', () => {
        const v = fromPos(f, Number(range.value));
        number.value = String(v);
        say(v);
        this.onChange(path, v, { sliding: true });
      });
      number.addEventListener('change', () => {
        if (number.value.trim() === '') return;
        const v = f.int ? Math.round(Number(number.value)) : Number(number.value);
        if (!Number.isFinite(v)) return;
        range.value = String(toPos(f, v));
        say(v);
        this.onChange(path, v);
      });
      update = (v) => {
        say(v);
        if (v === undefined || v === null) { number.value = ''; return; }
        number.value = String(v);
        range.value = String(toPos(f, v));
      };
      row.append(label, el('div', { className: 'inputs' }, [range, number, unit]));
    }
    row.append(el('p', { className: 'help', id: helpId, text: f.help }),
      el('p', { className: 'error', id: `${id}-error`, role: 'alert', hidden: true }));
    this.fields.set(path, { f, row, update, unit, say });
    return row;
  }

  /** The controls of the extra terms of `scenario`'s reference and disturbance, one group per term. */
  buildTerms(scenario) {
    for (const [section, keys] of Object.entries(TERM_KEYS)) {
      const box = this.terms[section];
      const extra = scenario?.[section]?.extra ?? [];
      box.add.disabled = extra.length >= MAX_TERMS;
      if (box.count === extra.length) continue;
      box.count = extra.length;
      for (const path of [...this.fields.keys()]) if (path.startsWith(`${section}.extra.`)) this.fields.delete(path);
      box.list.querySelectorAll(':scope > fieldset').forEach((node) => node.remove());
      extra.forEach((_, i) => {
        const title = `${section} term ${i + 2}`;
        const remove = el('button', { type: 'button', className: 'remove-term', text: 'remove', 'aria-label': `Remove ${title}` });
        remove.addEventListener('click', () => {
          const list = (this.scenario?.[section]?.extra ?? []).filter((__, j) => j !== i);
          this.onChange(`${section}.extra`, list);
        });
        const group = el('fieldset', { className: 'term', 'data-term': `${section}.extra.${i}` }, [
          el('legend', {}, [el('span', { text: `+ term ${i + 2}` }), remove])]);
        for (const key of keys) group.append(this.field(`${section}.extra.${i}.${key}`, termField(section, i, key)));
        box.list.append(group);
      });
    }
  }

  /** Show `scenario` in every control; lanes missing from it are off (their cards keep `laneStore`'s values). */
  show(scenario, laneStore) {
    this.scenario = scenario;
    this.buildTerms(scenario);
    for (const [path, { update }] of this.fields) {
      const parts = path.split('.');
      const value = parts[0] === 'lanes' && !scenario.lanes?.[parts[1]]
        ? getPath(laneStore, parts.slice(1).join('.')) : getPath(scenario, path);
      update(value);
    }
    for (const lane of LANES) {
      const on = Boolean(scenario.lanes?.[lane]);
      this.$(`lane-${lane}`).checked = on;
      this.root.querySelector(`.lane-card.lane-${lane}`).classList.toggle('off', !on);
    }
    this.refreshUnits(scenario);
  }

  /** Units and dimmed fields that follow the shape and injection point of each term. */
  refreshUnits(scenario) {
    this.scenario = scenario;
    const dim = (path, off) => this.fields.get(path)?.row.classList.toggle('dim', off);
    const disturbance = (prefix, term) => {
      const amplitude = this.fields.get(`${prefix}.amplitude`);
      if (amplitude) {
        amplitude.unit.textContent = DIST_UNITS[term?.where ?? 'output'] ?? '';
        amplitude.say?.(term?.amplitude); // the slider says the new unit too
      }
      dim(`${prefix}.frequency`, term?.kind !== 'sine');
      dim(`${prefix}.phase`, term?.kind !== 'sine');
      dim(`${prefix}.t0`, term?.kind === 'constant' || term?.kind === 'none');
    };
    const reference = (prefix, term) => {
      dim(`${prefix}.frequency`, term?.kind !== 'sine');
      dim(`${prefix}.phase`, term?.kind !== 'sine');
      dim(`${prefix}.t0`, term?.kind !== 'step');
    };
    disturbance('disturbance', scenario.disturbance);
    reference('reference', scenario.reference);
    (scenario.disturbance?.extra ?? []).forEach((term, i) => disturbance(`disturbance.extra.${i}`, term));
    (scenario.reference?.extra ?? []).forEach((term, i) => reference(`reference.extra.${i}`, term));
  }

  /**
   * While a run goes the preset is fixed. Lanes stay switchable: off hides a lane of the run, on shows it again;
   * a lane the run does not have waits for the next start (the page says so).
   */
  setRunning(running) {
    this.$('preset').disabled = running;
    for (const lane of LANES) {
      this.$(`lane-${lane}`).title = running
        ? 'Off hides this lane of the running run; a lane the run lacks joins at the next start (R)' : '';
    }
  }

  /** The row that shows an error about `path`: the control itself, else the nearest enclosing one. */
  rowFor(path) {
    let parts = String(path).split('.');
    while (parts.length) {
      const p = parts.join('.');
      const row = this.fields.get(p)?.row ?? this.root.querySelector(`[data-path="${CSS.escape(p)}"]`);
      if (row) return row;
      parts = parts.slice(0, -1);
    }
    return null;
  }

  /** Show `message` next to the control of `path`; returns false when no control matches. */
  showError(path, message) {
    const row = path ? this.rowFor(path) : null;
    if (!row) return false;
    const box = row.querySelector(':scope > .error');
    box.textContent = message;
    box.hidden = false;
    row.classList.add('invalid');
    markInvalid(row, box, true);
    const details = row.closest('details');
    if (details) details.open = true;
    return true;
  }

  clearError(path) {
    const row = this.rowFor(path);
    if (!row) return;
    const box = row.querySelector(':scope > .error');
    if (box) { box.hidden = true; box.textContent = ''; markInvalid(row, box, false); }
    row.classList.remove('invalid');
  }

  clearErrors() {
    for (const row of this.root.querySelectorAll('.invalid')) {
      row.classList.remove('invalid');
      const box = row.querySelector(':scope > .error');
      if (box) { box.hidden = true; box.textContent = ''; markInvalid(row, box, false); }
    }
  }

  /** A line under each lane's title: diverged, hidden, waiting for a restart, ... */
  laneStatus(lane, text, bad = false) {
    const p = this.root.querySelector(`.lane-card.lane-${lane} .lane-status`);
    if (!p) return;
    p.hidden = !text;
    setText(p, text ?? ''); // patched, not rewritten at every frame
    p.classList.toggle('bad', bad);
  }
}

let errorIds = 0;

/** Tie the error `box` of `row` to the row's own inputs (not those of the fields nested in it, as in a lane card):
 * `aria-invalid` on them and the box's id in their `aria-describedby`, or both taken away again. */
function markInvalid(row, box, invalid) {
  if (!box.id) box.id = `error-${++errorIds}`;
  const own = [...row.querySelectorAll('input, select')].filter((n) => n.closest('[data-path]') === row);
  for (const input of own) {
    const ids = (input.getAttribute('aria-describedby') ?? '').split(/\s+/).filter((t) => t && t !== box.id);
    if (invalid) ids.push(box.id);
    if (ids.length) input.setAttribute('aria-describedby', ids.join(' '));
    else input.removeAttribute('aria-describedby');
    if (invalid) input.setAttribute('aria-invalid', 'true');
    else input.removeAttribute('aria-invalid');
  }
}

// The sweep's definition: the base preset and its description, the horizon, the axes (a row each, in the syntax
// of `pm1r sweep --axis`), the Monte Carlo spreads, how many runs that makes, Run and Cancel, and the server's
// refusal in words with the fields it names marked. A sweep opened from the list fills the form as it was defined.

import { ApiError, NetworkError } from '../../api.js';
import { SWEEP_FINISHED } from '../../catalog.js';
import { el, listen } from '../../dom.js';
import { SWEEP_EVENTS } from '../../events.js';
import { axisPaths, DEFAULT_AXES, formOf, namedFields, requestBody, runsLine } from '../spec.js';

/**
 * `root`: the definition card (#sweep-form and its fields, #paths, #axes, #runs-count, #form-error, #btn-run,
 * #btn-cancel); `session`: the SweepSession; `words(err)`: an error in words.
 */
export function mount(root, store, { session, words }) {
  const $ = (id) => root.querySelector(`#${id}`);
  const form = $('sweep-form');
  const axes = $('axes');
  const [run, cancel, preset] = [$('btn-run'), $('btn-cancel'), $('preset')];

  function addAxis(path = '', values = '') {
    const n = axes.children.length;
    axes.append(el('div', { className: 'axis-row', 'data-axis': String(n) }, [
      el('input', { type: 'text', className: 'axis-path', list: 'paths', value: path, placeholder: 'lanes.adrc.omega',
        'aria-label': `axis ${n + 1}: field`, spellcheck: 'false' }),
      el('input', { type: 'text', className: 'axis-values', value: values, placeholder: '50:600:12',
        'aria-label': `axis ${n + 1}: values`, spellcheck: 'false' }),
      el('button', { type: 'button', className: 'axis-remove', title: 'Remove this axis', text: '×' }),
    ]));
    countRuns();
  }

  function axisRows() {
    return [...axes.querySelectorAll('.axis-row')].map((row) => ({
      row, path: row.querySelector('.axis-path').value.trim(), values: row.querySelector('.axis-values').value.trim(),
    })).filter((a) => a.path || a.values);
  }

  function monteCarlo() {
    const text = $('monte-carlo').value.trim();
    return $('mc-box').open && text ? text : null;
  }

  function countRuns() {
    const samples = monteCarlo() ? Number($('samples').value) || 1 : 1;
    $('runs-count').textContent = runsLine(axisRows(), samples);
  }

  function describePreset() {
    $('preset-description').textContent = store.state.presets.find((p) => p.name === preset.value)?.description ?? '';
  }

  function clearErrors() {
    $('form-error').hidden = true;
    root.querySelectorAll('.invalid').forEach((n) => n.classList.remove('invalid'));
  }

  function showError(err) {
    const detail = err instanceof ApiError || err instanceof NetworkError ? words(err) : String(err);
    $('form-error').textContent = detail;
    $('form-error').hidden = false;
    const rows = axisRows();
    const named = namedFields(detail, rows.map((a) => a.path));
    for (const a of rows) if (named.axes.includes(a.path)) a.row.classList.add('invalid');
    for (const path of named.fields) form.querySelector(`[data-path="${path}"]`)?.classList.add('invalid');
    run.disabled = false;
  }

  function fill(sweep) {
    const f = formOf(sweep);
    if (f.preset && store.state.presets.some((p) => p.name === f.preset)) preset.value = f.preset;
    $('duration').value = f.duration;
    axes.replaceChildren();
    for (const [path, values] of f.axes) addAxis(path, values);
    $('mc-box').open = f.mcOpen;
    $('monte-carlo').value = f.monteCarlo;
    $('samples').value = f.samples;
    $('seed').value = f.seed;
    describePreset();
    countRuns();
  }

  function presets(_, s) {
    preset.replaceChildren(...s.presets.map((p) => new Option(p.name, p.name)));
    preset.value = s.presets.some((p) => p.name === 'C3') ? 'C3' : s.presets[0]?.name;
    describePreset();
  }

  function onSubmit(event) {
    event.preventDefault();
    run.disabled = true;
    session.start(requestBody({ preset: preset.value, duration: $('duration').value.trim(), axes: axisRows(),
      monteCarlo: monteCarlo(), samples: $('samples').value, seed: $('seed').value }));
  }

  $('paths').replaceChildren(...axisPaths().map((p) => el('option', { value: p })));
  const offs = [
    listen(form, 'submit', onSubmit),
    listen(form, 'input', countRuns),
    listen($('mc-box'), 'toggle', countRuns),
    listen($('btn-add-axis'), 'click', () => addAxis()),
    listen(axes, 'click', (e) => {
      const remove = e.target instanceof Element ? e.target.closest('.axis-remove') : null;
      if (remove) { remove.closest('.axis-row').remove(); countRuns(); }
    }),
    listen(cancel, 'click', () => { cancel.disabled = true; session.cancel(); }),
    listen(preset, 'change', describePreset),
    store.on(SWEEP_EVENTS.presets, presets),
    store.on(SWEEP_EVENTS.sweep, ({ fresh, opened }, s) => {
      if (opened) fill(s.sweep);
      if (fresh && !SWEEP_FINISHED.has(s.sweep.status)) { run.disabled = true; cancel.disabled = false; }
    }),
    store.on(SWEEP_EVENTS.finished, () => { run.disabled = false; cancel.disabled = true; }),
    store.on(SWEEP_EVENTS.problem, ({ error, where }) => { if (where === 'form') showError(error); }),
    store.on(SWEEP_EVENTS.clearErrors, clearErrors),
  ];
  for (const [path, values] of DEFAULT_AXES) addAxis(path, values);
  return { destroy: () => offs.forEach((off) => off()) };
}

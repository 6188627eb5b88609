// "Fit the plant to a record": a CSV of the applied voltage and the measured angle (a rig's, or pm1r run --csv's)
// sent to POST /api/identifications with the scenario on screen as the model's structure and starting values; the
// fitted parameters shown with their 95 % intervals and the fit's quality, and "Apply" puts the fitted plant and
// the gains it implies into the scenario (the share link and the next run carry them).

import { el, listen } from '../dom.js';
import { diffOverrides } from '../scenario.js';

const MAX_BYTES = 8 << 20; // a larger file is refused here, before it is read (the server's own limit is its body)

// the columns the fit reads (server/services/identifications.py's names and aliases): the others are not sent
const KEPT = new Set(['t', 'time', 'u', 'v', 'voltage', 'y', 'q', 'lane']);

/** `text` (a CSV with a header row) with only the columns the fit reads, each row's values as they were. */
export function slimCsv(text) {
  const lines = text.split(/\r?\n/);
  const header = lines[0].split(',').map((h) => h.trim());
  const keep = header.map((h, i) => (KEPT.has(h.toLowerCase()) ? i : -1)).filter((i) => i >= 0);
  if (keep.length === header.length) return text;
  const pick = (line) => { const cells = line.split(','); return keep.map((i) => cells[i] ?? '').join(','); };
  return lines.filter((line, i) => i === 0 || line.trim() !== '').map(pick).join('\n');
}

const num = (x) => (x === null || x === undefined ? '–' : Number(x).toPrecision(4));

/** `root`: the page (#identify-file, #identify-status, #identify-result, #identify-apply); `api`, `editor`. */
export function mount(root, store, { api, editor }) {
  const $ = (id) => root.querySelector(`#${id}`);
  let fitted = null; // the last answer's overrides, applied by the button
  let asked = 0; // the newest request: an older answer that comes late is dropped

  const status = (text, bad = false) => {
    $('identify-status').textContent = text;
    $('identify-status').classList.toggle('error', bad);
  };

  function show(answer) {
    const rows = Object.entries(answer.parameters).map(([path, e]) => el('tr', {}, [
      el('th', { scope: 'row', text: path }), el('td', { text: num(e.value) }),
      el('td', { text: `${num(e.ci95[0])} … ${num(e.ci95[1])}` }), el('td', { text: e.unit })]));
    const f = answer.fit;
    $('identify-result').replaceChildren(
      el('table', { className: 'identify-table' }, [
        el('caption', { text: 'Fitted plant (95 % intervals)' }),
        el('thead', {}, [el('tr', {}, ['parameter', 'value', '95 % interval', 'unit'].map(
          (h) => el('th', { scope: 'col', text: h })))]),
        el('tbody', {}, rows)]),
      el('p', { className: 'help', text: `NRMSE ${num(f.nrmse_estimation)} on the fitted part, `
        + `${num(f.nrmse_holdout)} on the held-out end of the record (${f.samples} samples).` }));
    fitted = Object.fromEntries(Object.entries(answer.overrides).filter(([, v]) => v !== null));
    $('identify-apply').hidden = false;
  }

  async function chosen() {
    const file = $('identify-file').files?.[0];
    if (!file) return;
    if (file.size > MAX_BYTES) {
      status(`${file.name}: ${(file.size / 1e6).toFixed(1)} MB; at most ${MAX_BYTES / 1e6} MB can be fitted here`,
        true);
      return;
    }
    const mine = ++asked;
    fitted = null;
    $('identify-apply').hidden = true;
    $('identify-result').replaceChildren();
    status(`Fitting the plant to ${file.name}: a few seconds for a 20 s record…`);
    const s = store.state;
    try {
      const csv = slimCsv(await file.text());
      const answer = await api.identify({ csv, preset: s.presetName, overrides: diffOverrides(s.base, s.scenario) });
      if (mine !== asked) return;
      show(answer);
      status(`Fitted to ${file.name}. Apply puts this plant and its gains into the scenario.`);
    } catch (err) {
      if (mine === asked) status(`${file.name}: ${err.detail ?? err.message}`, true);
    }
  }

  function apply() {
    if (!fitted) return;
    const refused = Object.entries(fitted).filter(([path, value]) => !editor.change(path, value, { applied: true }))
      .map(([p]) => p);
    status(refused.length ? `Applied, except ${refused.join(', ')} (locked by the lesson).`
      : `Applied: ${Object.entries(fitted).map(([p, v]) => `${p} = ${num(v)}`).join(', ')}.`);
  }

  const offs = [listen($('identify-file'), 'change', chosen), listen($('identify-apply'), 'click', apply)];
  return { destroy: () => offs.forEach((off) => off()) };
}

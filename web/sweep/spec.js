// A sweep as the form shows it, without the page: what an axis text gives (the syntax of `pm1r sweep --axis`), how
// many runs a sweep makes, the body of POST /api/sweeps, the fields a server's message names, the form that shows a
// sweep the server keeps, its progress in words, and the live view's link to one configuration.

import { LANE_PARAMS, SCENARIO_FIELDS } from '../fields.js';
import { encodeShare } from '../scenario.js';

/** The axes a new page starts with. */
export const DEFAULT_AXES = Object.freeze([['lanes.adrc.omega', '50:600:12'], ['lanes.adrc.n_ext', '1,2,3']]);

/** Every path the live view has a control for (a select's aside), as suggestions for an axis. */
export function axisPaths() {
  const paths = [];
  for (const [lane, params] of Object.entries(LANE_PARAMS)) {
    for (const p of params) if (p.kind !== 'select') paths.push(`lanes.${lane}.${p.key}`);
  }
  for (const fields of Object.values(SCENARIO_FIELDS)) for (const f of fields) if (f.kind !== 'select') paths.push(f.path);
  paths.push('plant.J', 'plant.f_c', 'plant.f_v', 'plant.R', 'ts');
  return [...new Set(paths)];
}

/** How many values an axis text gives (null when it cannot tell: the server will). */
export function axisLength(text) {
  if (/^\[/.test(text)) { try { return JSON.parse(text).length; } catch { return null; } }
  const parts = text.split(':');
  if (!text.includes(',') && (parts.length === 3 || parts.length === 4)) return Number.parseInt(parts[2], 10) || null;
  return text ? text.split(',').length : null;
}

/**
 * The line under the form: configurations × samples = runs, for `axes` ([{ values }], their texts) and `samples`
 * (1 without Monte Carlo); empty when an axis's length cannot be told.
 */
export function runsLine(axes, samples = 1) {
  const configs = axes.map((a) => axisLength(a.values)).reduce((n, l) => (n === null || l === null ? null : n * l), 1);
  return configs === null ? ''
    : `${configs} configuration(s) × ${samples} sample(s) = ${configs * samples} runs, each with every lane of the preset`;
}

/**
 * The body of POST /api/sweeps from the form's values: `preset`, `duration` (text, empty: the preset's), `axes`
 * ([{ path, values }]), `monteCarlo` (the spreads' text, or null when folded away or empty), `samples`, `seed`.
 */
export function requestBody({ preset, duration = '', axes, monteCarlo = null, samples = 1, seed = 0 }) {
  const body = { preset, overrides: {}, axes: axes.map((a) => `${a.path}=${a.values}`) };
  if (String(duration).trim()) body.overrides.duration = Number(duration);
  if (monteCarlo) {
    body.monte_carlo = [monteCarlo];
    body.samples = Number(samples);
    body.seed = Number(seed);
  }
  return body;
}

/** The form's fields a message may name, by the words that name them, and their data-path. */
const NAMED = Object.freeze({ 'Monte Carlo': 'monte_carlo', samples: 'samples', seed: 'seed', duration: 'duration', preset: 'preset' });

/** What a server's message (a 422's detail) names: the axes of `paths` and the form's fields (their data-path). */
export function namedFields(detail, paths = []) {
  const axes = paths.filter((path) => path && detail.includes(`axis ${path} `));
  const fields = Object.entries(NAMED)
    .filter(([needle]) => detail.startsWith(needle) || detail.includes(`${needle}:`) || detail.includes(`${needle} =`))
    .map(([, path]) => path);
  return { axes, fields };
}

/** The form's values that define `sweep` (GET /api/sweeps/{id}) again: axes as [path, text], the spreads as text. */
export function formOf(sweep) {
  const text = (v) => (typeof v === 'string' ? v : JSON.stringify(v));
  const mc = sweep.monte_carlo.map((m) => `${m.path}=${m.distribution === 'normal' ? 'normal:' : ''}${m.mode}:${m.spread}`);
  return {
    preset: sweep.preset ?? null,
    duration: sweep.overrides?.duration ?? '',
    axes: sweep.axes.map((a) => [a.path, a.values.map(text).join(',')]),
    monteCarlo: mc.join(','),
    mcOpen: mc.length > 0,
    samples: String(sweep.samples),
    seed: String(sweep.seed),
  };
}

/** A duration in words: seconds, or minutes and seconds past one minute; '–' when not known. */
export const seconds = (s) => (s === null || s === undefined ? '–'
  : s < 60 ? `${s.toFixed(1)} s` : `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`);

/** What the progress card shows of `s` (a sweep as the server gives it), and the sentence said of it. */
export function progressOf(s) {
  return {
    status: s.status,
    done: String(s.done),
    total: String(s.total),
    max: s.total || 1,
    value: s.done,
    rate: s.rate ? s.rate.toPrecision(3) : '–',
    eta: seconds(s.eta),
    message: [s.message, `on ${s.backend}`].filter(Boolean).join(' · '),
    said: `Sweep ${s.status}: ${s.done} of ${s.total} runs${s.message ? `. ${s.message}` : ''}`,
  };
}

/** Whether an axis or a Monte Carlo field of `sweep` changes `lane` (a setting of another lane does not). */
export function touches(grid, sweep, lane) {
  const paths = [...grid.axes.map((a) => a.path), ...(sweep?.monte_carlo ?? []).map((m) => m.path)];
  return paths.some((p) => !p.startsWith('lanes.') || p === `lanes.${lane}` || p.startsWith(`lanes.${lane}.`));
}

/** The live view's URL for one configuration: the sweep's preset and overrides, and the axis values of that cell. */
export function liveLink(sweep, values) {
  const overrides = { ...(sweep.overrides ?? {}) };
  sweep.axes.forEach((axis, k) => { overrides[axis.path] = values[k]; });
  return `./#${encodeShare({ preset: sweep.preset, overrides })}`;
}

/** The sweep an address's hash names (#sweep=<16 hex digits>), or null. */
export function sweepOfHash(hash) {
  return /^#sweep=([0-9a-f]{16})$/.exec(String(hash ?? ''))?.[1] ?? null;
}

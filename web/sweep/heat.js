// The heat map's arithmetic, without the page: the viridis colour of a value, the ink (black or white) that stands
// out on it, the one colour scale shared by every lane, the words of a cell, and the roving tab stop the arrow keys
// move between the cells (anything with setAttribute and focus will do: the node tests use plain objects).

import { sig } from '../plot.js';

export const VIRIDIS = ['#440154', '#3b528b', '#21918c', '#5ec962', '#fde725'];

/** The viridis colour at `t` in [0, 1] (clamped), as [r, g, b] 0-255. */
export function rgbAt(t) {
  const x = Math.min(1, Math.max(0, t)) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(x));
  const mix = (a, b) => Math.round(a + (b - a) * (x - i));
  const rgb = (hex) => [1, 3, 5].map((k) => parseInt(hex.slice(k, k + 2), 16));
  const [a, b] = [rgb(VIRIDIS[i]), rgb(VIRIDIS[i + 1])];
  return [mix(a[0], b[0]), mix(a[1], b[1]), mix(a[2], b[2])];
}

/** The CSS colour at `t`. */
export const colour = (t) => `rgb(${rgbAt(t).join(', ')})`;

/** WCAG 2.1's relative luminance of an sRGB colour [0-255 each]. */
export function luminance(rgb) {
  const [r, g, b] = rgb.map((c) => { const s = c / 255; return s <= 0.04045 ? s / 12.92 : ((s + 0.055) / 1.055) ** 2.4; });
  return 0.2126 * r + 0.7152 * g + 0.0722 * b;
}

/** WCAG 2.1's contrast ratio of two sRGB colours. */
export function contrast(a, b) {
  const [hi, lo] = [luminance(a), luminance(b)].sort((x, y) => y - x);
  return (hi + 0.05) / (lo + 0.05);
}

/** Black or white, whichever stands out more on `rgb`: 4.58:1 or more on any colour (WCAG 1.4.3 asks 4.5:1). */
export function inkOn(rgb) {
  const l = luminance(rgb);
  return (l + 0.05) / 0.05 >= 1.05 / (l + 0.05) ? '#000' : '#fff';
}

/** An axis value as a tick label or in words. */
export const label = (v) => (typeof v === 'number' ? sig(v, 4) : typeof v === 'string' ? v : JSON.stringify(v));

/** A metric's value in a cell (null: the run failed). */
export const num = (v) => (v === null || v === undefined ? 'failed' : sig(v, 3));

/**
 * One shared colour scale for every lane of `grid` (GET /api/sweeps/{id}/grid): `at(v)` in [0, 1], log when the
 * finite values span more than a factor of 100; `empty` when there is none.
 */
export function scale(grid) {
  const values = Object.values(grid.lanes).flatMap((l) => [l.z].flat(3)).filter((v) => v !== null && Number.isFinite(v));
  const lo = Math.min(...values);
  const hi = Math.max(...values);
  const log = values.length > 0 && lo > 0 && hi / lo > 100;
  const at = (v) => {
    if (!values.length || hi === lo) return 0.5;
    return log ? Math.log(v / lo) / Math.log(hi / lo) : (v - lo) / (hi - lo);
  };
  return { lo, hi, log, at, empty: !values.length };
}

/** What cell (i, j) of `lane`'s map says: its axis values and its metric (and spread over the samples). */
export function cellWords(grid, data, i, j) {
  const [ax0, ax1] = grid.axes;
  const v = data.z[i][j];
  const spread = grid.samples > 1 && v !== null ? ` (${num(data.low[i][j])} … ${num(data.high[i][j])})` : '';
  return `${ax0.path} = ${label(ax0.values[i])}, ${ax1.path} = ${label(ax1.values[j])}: `
    + `${grid.metric} ${v === null && data.cancelled ? 'failed or not run' : num(v)}${spread}`;
}

/** Where an arrow key (or Home, End) moves from cell (i, j) of an n0 × n1 map: axis 0 across, axis 1 upwards. */
export const STEPS = Object.freeze({
  ArrowRight: (i, j, n0) => [Math.min(n0 - 1, i + 1), j],
  ArrowLeft: (i, j) => [Math.max(0, i - 1), j],
  ArrowUp: (i, j, n0, n1) => [i, Math.min(n1 - 1, j + 1)],
  ArrowDown: (i, j) => [i, Math.max(0, j - 1)],
  Home: (i, j) => [0, j],
  End: (i, j, n0) => [n0 - 1, j],
});

/** The cell `key` moves to from (i, j) of an n0 × n1 map, or null when the key does not move. */
export function step(key, i, j, n0, n1) {
  return Object.hasOwn(STEPS, key) ? STEPS[key](i, j, n0, n1) : null;
}

/** The roving tab stop: `cell` takes it (and the focus) from the others of its map (`cells`: rows of cells). */
export function rove(cells, cell) {
  for (const c of cells.flat()) c.setAttribute('tabindex', c === cell ? '0' : '-1');
  cell.focus();
}

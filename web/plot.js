// What every plot of the dashboard shares: the one loader of uPlot (from npm, served under vendor/), the theme of
// the axes, the number formatters (also of the text around the plots), log axes, and a set that destroys its plots
// when they are replaced, so no uPlot instance outlives the figure it drew.

const UPLOT_JS = './vendor/uplot/uPlot.esm.js';
const UPLOT_CSS = 'vendor/uplot/uPlot.min.css';

let loading = null;

/** uPlot, imported once, with its stylesheet in the page; null when it is not installed. */
export function loadUPlot() {
  loading ??= import(UPLOT_JS).then((module) => {
    if (!document.querySelector(`link[href="${UPLOT_CSS}"]`)) {
      const link = document.createElement('link');
      link.rel = 'stylesheet';
      link.href = UPLOT_CSS;
      document.head.prepend(link);
    }
    return module.default;
  }, () => null);
  return loading;
}

/** The axes' look: grid and tick colours, fonts that follow the page's font size (the large-font mode too). */
export function theme() {
  const rem = parseFloat(getComputedStyle(document.documentElement).fontSize) || 15;
  return {
    rem,
    font: `${Math.round(rem * 0.8)}px system-ui, sans-serif`,
    labelFont: `600 ${Math.round(rem * 0.85)}px system-ui, sans-serif`,
    grid: { stroke: '#e6e8ec' },
    ticks: { stroke: '#d0d4da' },
  };
}

/** uPlot's distribution of a scale: 3 is logarithmic (base 10), 1 linear. */
export const distr = (log) => (log ? 3 : 1);

/** Plots that are destroyed together, before the ones that replace them are drawn. */
export class PlotSet {
  constructor() {
    this.plots = [];
  }

  add(plot) {
    this.plots.push(plot);
    return plot;
  }

  destroy() {
    for (const plot of this.plots) plot.destroy();
    this.plots = [];
  }
}

// ---- numbers as text -----------------------------------------------------------------------------------------------

/** A number in at most `digits` significant digits (exponent notation outside 1e-3..1e5), anything else as text. */
export function fmt(value, digits = 4) {
  if (typeof value !== 'number') return value === null || value === undefined ? '–' : String(value);
  if (!Number.isFinite(value)) return '–';
  if (value === 0) return '0';
  const abs = Math.abs(value);
  if (abs >= 1e5 || abs < 1e-3) return value.toExponential(digits - 2).replace('e+', 'e');
  return String(Number(value.toPrecision(digits)));
}

/** A number rounded to `digits` significant digits, in JavaScript's shortest notation. */
export const sig = (value, digits) => Number(value.toPrecision(digits)).toString();

/** A value under the cursor in a legend. */
export function valueFmt(u, v) {
  if (v === null || v === undefined) return '–';
  const a = Math.abs(v);
  return a !== 0 && (a < 1e-3 || a >= 1e5) ? v.toExponential(2) : v.toPrecision(4);
}

/** A tick label of a value axis. */
export function tickFmt(v) {
  if (v === null) return '';
  const a = Math.abs(v);
  return a !== 0 && (a < 1e-3 || a >= 1e5) ? v.toExponential(1) : String(Number(v.toPrecision(6)));
}

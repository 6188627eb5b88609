"""``pm1r sweep --plot``: a heat map (two axes) or a line plot (one axis) of a metric, one panel per lane, with
cell values and tick labels only where they fit, and a lane the axes do not touch said to be unchanged."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

import sim_core
from sim_core import Sweep, SweepResult

from .tables import value


def panel_title(result: SweepResult, lane: str, grey: str = "") -> str:
    """A lane's panel title: its controller, and the configurations without a value and why."""
    failed, cancelled = result.failed_configs(lane), result.cancelled_configs(lane)
    notes = ([f"{failed} failed"] if failed else []) + ([f"{cancelled} not done"] if cancelled else [])
    return f"{lane} ({result.lanes[lane]})" + (f": {', '.join(notes)}{grey}" if notes else "")


def untouched(sweep: Sweep, lane: str) -> bool:
    """Whether no axis and no Monte Carlo field changes ``lane``: each names another lane's setting."""
    paths = [a.path for a in sweep.axes] + [f.path for f in sweep.monte_carlo]
    return all(p.startswith("lanes.") and not p.startswith(f"lanes.{lane}.") and p != f"lanes.{lane}" for p in paths)


def thinned(n: int, length_pt: float, label_pt: float) -> int:
    """Every how many ticks a label fits: ``n`` ticks over ``length_pt``, each label ``label_pt`` long."""
    return max(1, math.ceil(n * label_pt / max(length_pt, 1.0)))


TICK_PT = 10.0  # a tick label's font size [pt] (matplotlib's default)
VALUE_PT = 6.0  # a cell value's font size [pt]


def write_plot(result: SweepResult, metric: str, path: Path) -> None:
    """A heat map (two axes) or a line plot (one axis) of ``metric``, one panel per lane, on one colour/y scale."""
    plot_figure(result, metric).savefig(str(path), dpi=120)


def _say_unchanged(ax: Any, lane: str, metric: str, values: np.ndarray) -> None:
    """A lane no axis changes: said in words, not drawn flat."""
    values = values[np.isfinite(values)]
    same = f"{values[0]:.4g} in every configuration" if values.size and np.ptp(values) == 0 else "see the table"
    ax.text(0.5, 0.5, f"unchanged: the axes do not\ntouch {lane}; {metric} =\n{same}", ha="center", va="center",
            transform=ax.transAxes)
    ax.set_axis_off()  # (not its ticks: they are shared with the other panels)


def plot_figure(result: SweepResult, metric: str) -> Any:
    """The figure of ``write_plot`` (a matplotlib Figure)."""
    from matplotlib import colormaps
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.figure import Figure

    s = result.sweep
    lanes = list(result.lanes)
    grids = {lane: result.grid(lane, metric) for lane in lanes}
    finite = np.concatenate([g[0][np.isfinite(g[0])] for g in grids.values()] + [np.zeros(0)])
    label = f"{metric} [{sim_core.UNITS[metric]}]" + (f", mean of {s.samples} samples" if s.samples > 1 else "")
    log = finite.size > 0 and finite.min() > 0 and finite.max() / finite.min() > 100
    fig = Figure(figsize=(4.8 * len(lanes) + 1.2, 4.2), layout="constrained")
    axs = fig.subplots(1, len(lanes), sharey=True, squeeze=False)[0]
    ax0 = s.axes[0]
    numeric0 = all(isinstance(v, int | float) and not isinstance(v, bool) for v in ax0.values)
    if len(s.axes) == 1:
        for ax, lane in zip(axs, lanes, strict=True):
            mean, low, high = grids[lane]
            if untouched(s, lane):
                _say_unchanged(ax, lane, metric, mean)
                ax.set_title(panel_title(result, lane))
                continue
            x = np.array(ax0.values, dtype=float) if numeric0 else np.arange(len(ax0))
            ax.plot(x, mean, marker="o", ms=3)
            if s.samples > 1:
                ax.fill_between(x, low, high, alpha=0.25, label=f"min-max over {s.samples} samples")
                ax.legend(loc="best", fontsize="small")
            if numeric0 and ax0.kind == "log":
                ax.set_xscale("log")
            if not numeric0:
                ax.set_xticks(x, [value(v) for v in ax0.values], rotation=45, ha="right")
            if log:
                ax.set_yscale("log")
            ax.set_title(panel_title(result, lane))
            ax.set_xlabel(ax0.path)
            ax.grid(True, alpha=0.3)
        axs[0].set_ylabel(label)
    else:
        ax1 = s.axes[1]
        cmap = colormaps["viridis"].with_extremes(bad="lightgrey")  # failed configurations
        norm: Normalize = Normalize()
        if finite.size:
            norm = LogNorm(finite.min(), finite.max()) if log else Normalize(finite.min(), finite.max())
        image = None
        fig.draw_without_rendering()  # the panels' sizes, for what fits in them
        for ax, lane in zip(axs, lanes, strict=True):
            mean = grids[lane][0]
            if untouched(s, lane):  # a flat map would say nothing: say it in words
                _say_unchanged(ax, lane, metric, mean)
                ax.set_title(panel_title(result, lane))
                continue
            image = ax.imshow(np.ma.masked_invalid(mean.T), origin="lower", aspect="auto", norm=norm,
                              cmap=cmap, interpolation="nearest")
            box = ax.get_window_extent()
            w_pt, h_pt = box.width * 72 / fig.dpi, box.height * 72 / fig.dpi  # the panel [pt]
            x_labels = [value(v) for v in ax0.values]
            # upright labels, each about 0.62 em a character wide, a space between two
            every0 = thinned(len(ax0), w_pt, 0.62 * TICK_PT * max(map(len, x_labels)) + TICK_PT)
            every1 = thinned(len(ax1), h_pt, 1.3 * TICK_PT)
            ax.set_xticks(range(0, len(ax0), every0), x_labels[::every0])
            ax.set_yticks(range(0, len(ax1), every1), [value(v) for v in ax1.values][::every1])
            ax.set_xlabel(ax0.path)
            cell_w, cell_h = w_pt / len(ax0), h_pt / len(ax1)
            for (i, j), v in np.ndenumerate(mean):  # the numbers where they fit in their cell
                text = f"{v:.3g}"
                if math.isfinite(v) and 0.62 * VALUE_PT * len(text) + 2 <= cell_w and 1.3 * VALUE_PT <= cell_h:
                    light = float(norm(v)) > 0.6  # viridis is light at its top
                    ax.text(i, j, text, ha="center", va="center", fontsize=VALUE_PT, color="k" if light else "w")
            ax.set_title(panel_title(result, lane, " (grey)"))
        axs[0].set_ylabel(ax1.path)
        if image is not None:
            fig.colorbar(image, ax=list(axs), label=label)
    cut = "" if result.not_run is None else f" (cancelled after {result.done} of {s.n_runs} runs)"
    fig.suptitle(f"{s.base.name}: {metric}{cut}")
    return fig

"""pm1r sweep --plot readable at any size: tick labels that do not overprint, cell values only where they fit,
and a lane no axis touches said to be unchanged instead of drawn as a flat map."""

from __future__ import annotations

from typing import Any

import pytest

import sim_core
from server.cli.sweep_plot import plot_figure
from sim_core.axes import parse_axis
from sim_core.sweep import Sweep, run_sweep


def result(omega: str, n_ext: str | None) -> sim_core.SweepResult:
    axes = (parse_axis(f"lanes.adrc.omega={omega}"),) + ((parse_axis(f"lanes.adrc.n_ext={n_ext}"),) if n_ext else ())
    return run_sweep(Sweep(sim_core.preset("C3", {"duration": 0.2}), axes))


def panels(fig: Any) -> dict[str, Any]:
    """The lanes' panels by title (the colour bar left out)."""
    return {ax.get_title().split(" ")[0]: ax for ax in fig.axes if ax.get_title()}


def drawn(fig: Any) -> Any:
    """Draw the figure as savefig does (Agg) and return the renderer, for the texts' extents."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    return renderer


def overlapping(boxes: list[Any]) -> int:
    return sum(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])


def test_a_40_by_3_grid_neither_overprints_its_ticks_nor_its_cells() -> None:
    fig = plot_figure(result("100:600:40", "1,2,3"), "iae")
    renderer = drawn(fig)
    adrc = panels(fig)["adrc"]
    labels = [t for t in adrc.get_xticklabels() if t.get_text()]
    assert 2 <= len(labels) < 40  # thinned, not gone
    assert overlapping([t.get_window_extent(renderer) for t in labels]) == 0
    values = [t for t in adrc.texts]
    cell_w = adrc.get_window_extent(renderer).width / 40
    assert all(t.get_window_extent(renderer).width <= cell_w for t in values)  # none wider than its cell


def test_a_small_grid_shows_every_value_and_a_lane_the_axes_miss_is_said_unchanged() -> None:
    res = result("100:300:3", "1,2")
    fig = plot_figure(res, "iae")
    drawn(fig)
    adrc, mfc = panels(fig)["adrc"], panels(fig)["mfc"]
    mean = res.grid("adrc", "iae")[0]
    assert sorted(float(t.get_text()) for t in adrc.texts) == pytest.approx(sorted(mean.ravel()), rel=1e-2)
    assert not mfc.images and len(mfc.texts) == 1
    said = mfc.texts[0].get_text()
    assert "unchanged" in said and f"{res.grid('mfc', 'iae')[0][0, 0]:.4g} in every configuration" in said


def test_one_axis_plots_the_lane_it_touches_and_names_the_other() -> None:
    fig = plot_figure(result("100:300:5", None), "iae")
    adrc, mfc = panels(fig)["adrc"], panels(fig)["mfc"]
    assert len(adrc.lines) == 1 and not mfc.lines and "unchanged" in mfc.texts[0].get_text()

"""The reproduction report's frequency-response figures: the core analysis's curves for each case, the
disturbance's frequencies marked, and a run that saturates said not to be described by them."""

from __future__ import annotations

import numpy as np
import pytest

import sim_core
from server.cli import report
from sim_core import paper
from sim_core.analysis import analyze, default_omega


def test_one_frequency_figure_per_case() -> None:
    specs = report.frequency_figures(paper.CASES)
    assert [s.file for s in specs] == [f"frequency-{name}.png" for name in paper.CASES]
    assert all(s.kind == "frequency" and s.number is None for s in specs)


@pytest.mark.parametrize(("name", "saturates"), [("C3", True), ("C3-motor", False)])
def test_the_figure_draws_the_analysis_and_says_when_the_run_saturates(name: str, saturates: bool) -> None:
    result = sim_core.simulate(sim_core.preset(name))
    (spec,) = [s for s in report.frequency_figures([name])]
    fig = report.draw(spec, result)
    lines = {ln.get_gid(): ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid()}
    a = analyze(result.scenario, default_omega(result.scenario.ts, report.FREQUENCY_POINTS))
    for lane, la in a.lanes.items():
        np.testing.assert_allclose(lines[f"{lane}/e_dist"].get_ydata(),
                                   la.response("output_disturbance", "e").magnitude, rtol=1e-12)
        np.testing.assert_allclose(lines[f"{lane}/loop_gain"].get_ydata(), la.loop_gain.magnitude, rtol=1e-12)
    marked = [ln.get_xdata()[0] for ax in fig.axes for ln in ax.get_lines() if not ln.get_gid()
              and len(set(ln.get_xdata())) == 1]
    assert 12.0 in marked
    texts = " ".join(t.get_text() for ax in fig.axes for t in ax.texts)
    sat = max(lane.metrics["sat_frac"] for lane in result.lanes.values())
    assert ("linear view does not describe this run" in texts) == saturates == (sat > report.SAT_NOTE)

"""``pm1r tune`` and ``pm1r compare`` end to end (``main([...])`` in-process): --json against the library, the
text summary, bad input with exit code 2, and compare's fronts checked against its own candidates."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from server.cli import main
from sim_core import paper, preset
from sim_core.tune import parse_constraint, tune

TUNE = ["tune", "--preset", "C1-motor", "--lane", "adrc", "--duration", "2", "--param", "lanes.adrc.omega=50:1500",
        "--param", "lanes.adrc.kp=1:1e4", "--objective", "iae", "--constraint", "tv_u<40", "--budget", "40",
        "--seed", "5"]


def test_json_equals_the_library_result(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*TUNE, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    lib = tune(preset("C1-motor", {"duration": 2.0}), "adrc",
               {"lanes.adrc.omega": (50.0, 1500.0), "lanes.adrc.kp": (1.0, 1e4)}, "iae",
               [parse_constraint("tv_u<40")], budget=40, seed=5)
    assert out["best"] == lib.best
    assert out["metrics"] == lib.metrics
    assert out["evaluations"] == lib.evaluations <= 40
    assert out["feasible"] is lib.feasible is True
    assert out["history"] == [{"evaluations": h.evaluations, "objective": h.objective, "violation": h.violation,
                               "feasible": h.feasible} for h in lib.history]


def test_a_tune_on_a_dask_cluster_finds_the_same_best_bit_for_bit(capsys: pytest.CaptureFixture[str],
                                                                   dask_cluster: Any) -> None:
    """Its batches split across the cluster's two worker processes: the same runs, the same arithmetic."""
    assert main([*TUNE, "--json"]) == 0
    here = json.loads(capsys.readouterr().out)
    assert main([*TUNE, "--json", "--dask", dask_cluster.scheduler_address]) == 0
    there = json.loads(capsys.readouterr().out)
    assert there == here and there["evaluations"] == 40


def test_the_summary_says_an_impossible_constraint_is_not_met(capsys: pytest.CaptureFixture[str]) -> None:
    argv = [a if a != "tv_u<40" else "tv_u<0.01" for a in TUNE]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "INFEASIBLE: no candidate met the constraints" in out
    assert "lanes.adrc.omega" in out and "tv_u" in out


@pytest.mark.parametrize(("change", "message"), [
    (("lanes.adrc.omega=50:1500", "lanes.adrc.omegax=50:1500"), "unknown field 'lanes.adrc.omegax'"),
    (("lanes.adrc.omega=50:1500", "lanes.adrc.omega=1500:50"), "lanes.adrc.omega=1500:50: needs finite LO < HI"),
    (("lanes.adrc.omega=50:1500", "lanes.adrc.omega=50"), "expected PATH=LO:HI"),
    (("iae", "speed"), "objective = 'speed': unknown"),
    (("tv_u<40", "tv_u=40"), "--constraint 'tv_u=40': expected QUANTITY<VALUE"),
    (("tv_u<40", "speed<40"), "unknown quantity 'speed'"),
    (("40", "0"), "--budget 0: must be >= 1"),
    (("adrc", "pd"), "lane = 'pd': not in the scenario"),
])
def test_bad_input_exits_2_naming_the_field(change: tuple[str, str], message: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    old, new = change
    argv = [new if a == old else a for a in TUNE]
    assert argv != TUNE
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_compare_tunes_each_lane_and_its_front_is_undominated(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    plot = tmp_path / "fair.png"
    argv = ["compare", "--preset", "C3-motor", "--duration", "2", "--lanes", "adrc,pd", "--objective", "iae",
            "--constraint", "tv_u<200", "--budget", "24", "--seed", "1", "--json", "--plot", str(plot)]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert plot.stat().st_size > 10_000
    assert list(out["lanes"]) == ["adrc", "pd"]
    for lane, r in out["lanes"].items():
        assert set(r["best"]) >= {f"lanes.{lane}.kp", f"lanes.{lane}.kd"}
        assert r["evaluations"] <= 24
        front = np.array([[p["iae"], p["tv_u"], p["noise_u_hf"]] for p in r["front"]])
        assert front.shape[0] >= 1 and np.all(front[:, 1] < 200)
        for i, p in enumerate(front):  # nothing on the front dominates another point of it
            others = np.delete(front, i, axis=0)
            assert not np.any(np.all(others <= p, axis=1) & np.any(others < p, axis=1))
        if r["feasible"]:  # the best is on the front: nothing feasible has a lower objective
            assert r["metrics"]["iae"] == pytest.approx(front[:, 0].min())


def test_compare_refuses_a_param_of_a_lane_not_compared(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["compare", "--preset", "C3-motor", "--lanes", "adrc", "--param", "lanes.mfc.kp=1:10", "--budget", "8"]
    assert main(argv) == 2
    assert "--param lanes.mfc.kp: name a field of one of --lanes" in capsys.readouterr().err


def test_reproduce_best_tunes_both_lanes_within_the_papers_effort(monkeypatch: pytest.MonkeyPatch,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from server.cli import reproduce as cli
    from sim_core import simulate

    short = {"C1-motor": simulate(preset("C1-motor", {"duration": 2.0}))}
    monkeypatch.setattr(cli, "reproduce", lambda: (short, paper.evaluate_all(short, {})))
    assert main(["reproduce", "--best", "--best-budget", "48", "--json"]) == 0
    best = json.loads(capsys.readouterr().out)["best"]
    paper_lanes = short["C1-motor"].lanes
    tv = max(lane.metrics["tv_u"] for lane in paper_lanes.values())
    for lane, r in best["cases"]["C1-motor"].items():
        assert r["feasible"] and r["evaluations"] <= 48
        assert r["metrics"]["tv_u"] <= tv
        assert r["metrics"]["iae"] <= paper_lanes[lane].metrics["iae"]  # the search starts from the paper's gains
    assert [c["preset"] for c in best["claims"]] == ["C1-motor"]
    assert main(["reproduce", "--best", "--best-budget", "16"]) == 0
    assert "== both at their best" in capsys.readouterr().out
    assert main(["reproduce", "--best", "--best-budget", "0"]) == 2

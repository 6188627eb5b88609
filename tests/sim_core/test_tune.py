"""``sim_core.tune``: the search against a brute-force grid of the same space, its constraints checked again by
independent paths (the single-run kernel, the analysis), infeasibility, reproducibility, the space's mapping and
the Pareto front against a direct pairwise check."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sim_core import ScenarioError, preset, simulate, simulate_many, with_overrides
from sim_core.analysis import analyze
from sim_core.tune import Param, Progress, make_space, pareto_front, parse_constraint, parse_param, tune

BASE = preset("C1-motor", {"duration": 3.0, "lanes.mfc": None})
SPACE = {"lanes.adrc.omega": (50.0, 1500.0), "lanes.adrc.kp": (1.0, 1e4)}
TV = parse_constraint("tv_u<40")


def test_tuning_matches_the_best_of_a_dense_grid_with_a_quarter_of_its_runs() -> None:
    n = 30  # the grid: 30 x 30 log-spaced points of the same space, every one run
    omega, kp = np.geomspace(50.0, 1500.0, n), np.geomspace(1.0, 1e4, n)
    grid = [with_overrides(BASE, {"lanes.adrc.omega": float(a), "lanes.adrc.kp": float(b)})
            for a, b in itertools.product(omega, kp)]
    runs = [r.lanes["adrc"].metrics for r in simulate_many(grid)]
    iae = np.array([m["iae"] for m in runs])
    ok = np.array([m["tv_u"] < 40.0 for m in runs])
    assert 0 < ok.sum() < len(grid)  # the constraint matters: it cuts the grid
    grid_best = float(iae[ok].min())
    assert grid_best > float(iae.min())  # ... and it is active: the unconstrained best breaks it
    budget = len(grid) // 4
    result = tune(BASE, "adrc", SPACE, "iae", [TV], budget=budget, seed=0)
    assert result.feasible and result.evaluations <= budget
    assert result.value <= 1.01 * grid_best, (result.value, grid_best)
    assert result.metrics["tv_u"] < 40.0


def test_the_result_meets_its_constraints_when_run_again_alone_and_analysed() -> None:
    cons = [TV, parse_constraint("max_e<0.01"), parse_constraint("phase_margin_deg>35"),
            parse_constraint("modulus_margin>0.45")]
    result = tune(BASE, "adrc", SPACE, "iae", cons, budget=96, seed=3)
    assert result.feasible
    again = simulate(result.scenario).lanes["adrc"]  # the single-run kernel, not the batch one
    assert again.metrics["tv_u"] < 40.0 and again.metrics["max_e"] < 0.01
    assert again.metrics["iae"] == pytest.approx(result.value, rel=1e-9)
    lane = analyze(result.scenario).lanes["adrc"]
    assert lane.stable and lane.margins.phase_margin_deg is not None and lane.margins.phase_margin_deg > 35.0
    assert float(np.min(np.abs(1.0 + lane.loop_gain.response))) > 0.45
    # feasibility first: the best is the lowest objective among the feasible candidates, whatever the others'
    c = result.candidates
    assert result.value == float(c.columns["iae"][c.feasible].min())
    assert np.any(~c.feasible & (c.columns["iae"] < result.value))  # infeasible candidates did better


def test_an_impossible_constraint_gives_the_least_violating_candidate_marked_infeasible() -> None:
    result = tune(BASE, "adrc", SPACE, "iae", [parse_constraint("tv_u<0.01")], budget=48, seed=1)
    assert not result.feasible and result.violation > 0
    assert result.metrics["tv_u"] > 0.01
    c = result.candidates
    assert not c.feasible.any()
    assert result.violation == float(c.violation.min())
    assert result.violation == pytest.approx((result.metrics["tv_u"] - 0.01) / 0.01)
    assert result.history[-1].violation == result.violation and not result.history[-1].feasible


def test_the_same_seed_gives_the_same_best_bit_for_bit() -> None:
    a = tune(BASE, "adrc", SPACE, "itae", [TV], budget=64, seed=7)
    b = tune(BASE, "adrc", SPACE, "itae", [TV], budget=64, seed=7)
    c = tune(BASE, "adrc", SPACE, "itae", [TV], budget=64, seed=8)
    assert a.best == b.best and a.metrics == b.metrics and a.history == b.history
    assert np.array_equal(a.candidates.values, b.candidates.values)
    assert not np.array_equal(a.candidates.values, c.candidates.values)


def test_the_budget_bounds_the_runs_and_the_history_is_monotone() -> None:
    result = tune(BASE, "adrc", SPACE, "iae", [TV], budget=37, seed=2)
    assert result.evaluations == len(result.candidates) <= 37
    keys = [(h.violation, h.objective) for h in result.history]
    assert keys == sorted(keys, reverse=True)
    assert result.history[-1].evaluations == result.evaluations


def test_other_lanes_and_scenario_fields_are_searched_as_dotted_paths() -> None:
    base = preset("C3-motor", {"duration": 2.0})  # two lanes: only the tuned one runs
    result = tune(base, "mfc", {"lanes.mfc.kd": (1.0, 100.0), "lanes.mfc.window": (3, 12)}, "iae", budget=24,
                  seed=0, population=8)
    assert list(result.scenario.lanes) == ["mfc"]
    assert isinstance(result.best["lanes.mfc.window"], int)  # (the field is an integer: so is its value)
    assert 3 <= result.best["lanes.mfc.window"] <= 12


def test_the_space_is_log_where_it_spans_decades_and_integer_fields_take_each_integer() -> None:
    space = make_space(BASE, {"lanes.adrc.omega": (50.0, 1500.0), "lanes.adrc.kd": (1.0, 5.0),
                              "lanes.adrc.n_ext": (1, 3)}, "adrc")
    omega, kd, n_ext = space.params
    assert (omega.scale, kd.scale, n_ext.integer) == ("log", "linear", True)
    u = np.array([0.0, 0.5, 1.0])
    assert omega.value(u) == pytest.approx([50.0, np.sqrt(50.0 * 1500.0), 1500.0])
    assert kd.value(u) == pytest.approx([1.0, 3.0, 5.0])
    counts = np.unique(n_ext.value(np.linspace(0.0, 1.0, 3001)), return_counts=True)
    assert counts[0].tolist() == [1.0, 2.0, 3.0] and counts[1].max() - counts[1].min() <= 2
    assert Param("x", 1.0, 100.0, "log").unit(10.0) == pytest.approx(0.5)


@pytest.mark.parametrize(("params", "kwargs", "message"), [
    ({"lanes.adrc.omegaa": (1.0, 2.0)}, {}, "unknown field 'lanes.adrc.omegaa'"),
    ({"lanes.adrc.omega": (500.0, 100.0)}, {}, "lanes.adrc.omega=500:100: needs finite LO < HI"),
    ({"lanes.adrc.omega": (50.0, 3000.0)}, {}, "the end 3000 is not valid"),  # Euler's ESO: omega ts < 2
    ({"lanes.mfc.kp": (1.0, 2.0)}, {}, "the tuned lane is 'adrc'"),
    ({"lanes.adrc.discretization": (0.0, 1.0)}, {}, "not a number"),
    ({"lanes.adrc.n_ext": (1.0, 2.5)}, {}, "LO and HI must be integers"),
    (SPACE, {"objective": "speed"}, "objective = 'speed': unknown"),
    (SPACE, {"budget": 0}, "budget = 0: must be an integer >= 1"),
    (SPACE, {"lane": "pd"}, "lane = 'pd': not in the scenario"),
])
def test_bad_input_names_the_field_the_value_and_the_range(params: dict[str, tuple[float, float]],
                                                           kwargs: dict[str, object], message: str) -> None:
    args: dict[str, object] = {"lane": "adrc", "objective": "iae", "budget": 8, **kwargs}
    with pytest.raises(ScenarioError, match=message.replace("(", r"\(").replace(")", r"\)")):
        tune(BASE, args.pop("lane"), params, **args)  # type: ignore[arg-type]


@pytest.mark.parametrize(("text", "message"), [
    ("tv_u=40", "expected QUANTITY<VALUE"), ("speed<3", "unknown quantity 'speed'"),
    ("tv_u<abc", "the bound .abc. is not a number"), ("tv_u<inf", "must be finite"),
])
def test_malformed_constraints_are_refused(text: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        parse_constraint(text)


def test_constraints_and_params_parse() -> None:
    c = parse_constraint(" phase_margin_deg >= 45 ")
    assert (c.quantity, c.sense, c.bound, c.on_loop) == ("phase_margin_deg", ">", 45.0, True)
    assert c.violation(np.array([50.0, 36.0, np.nan])).tolist() == [0.0, pytest.approx(0.2), np.inf]
    assert parse_param("lanes.adrc.omega=50:1500:linear") == ("lanes.adrc.omega", 50.0, 1500.0, "linear")
    with pytest.raises(ScenarioError, match="expected PATH=LO:HI"):
        parse_param("lanes.adrc.omega=50")


def test_the_pareto_front_is_the_set_no_other_point_dominates() -> None:
    rng = np.random.default_rng(4)
    points = np.round(rng.random((300, 3)) * 20)  # rounded: ties and repeated points
    points[5] = np.nan
    front = set(pareto_front(points).tolist())
    finite = [i for i in range(300) if np.all(np.isfinite(points[i]))]
    for i in finite:
        dominated = any(np.all(points[j] <= points[i]) and np.any(points[j] < points[i]) for j in finite)
        if dominated:
            assert i not in front
        else:  # undominated: it or an equal point is on the front, once
            equal = {j for j in finite if np.array_equal(points[j], points[i])}
            assert len(equal & front) == 1
    assert 5 not in front


def test_progress_is_told_after_each_batch_and_an_exception_in_it_cancels() -> None:
    seen: list[int] = []

    def progress(p: Progress) -> None:
        seen.append(p.evaluations)
        assert p.budget == 64 and p.best.evaluations == p.evaluations
        if p.evaluations >= 32:
            raise KeyboardInterrupt  # a cancel: the search stops here, nothing more is run

    with pytest.raises(KeyboardInterrupt):
        tune(BASE, "adrc", SPACE, "iae", [TV], budget=64, seed=0, population=16, progress=progress)
    assert seen == [17, 33]  # (the first batch: 16 of a Latin hypercube and the preset's own gains)


def test_a_tune_is_never_worse_than_its_feasible_start() -> None:
    start = simulate(BASE).lanes["adrc"].metrics  # the preset's own gains lie in SPACE and meet tv_u<40
    assert start["tv_u"] < 40.0
    result = tune(BASE, "adrc", SPACE, "iae", [TV], budget=8, seed=0, population=8)  # one batch, no search
    assert result.feasible and result.value <= start["iae"]
    assert result.evaluations == 8 and result.candidates.values[7].tolist() == [300.0, 6.0]

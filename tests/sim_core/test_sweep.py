"""Sweeps: axis and Monte Carlo parsing, grid expansion, seeded draws, results equal to single runs, best/worst."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from sim_core import METRICS, ScenarioError, preset, simulate, with_overrides
from sim_core.axes import Axis, axis_size, parse_axis, parse_axis_values, split_axis
from sim_core.monte_carlo import MonteCarloField, parse_monte_carlo
from sim_core.sweep import STATUSES, Sweep, SweepResult, assemble, chunk_bounds, run_chunk, run_sweep

METRIC_NAMES = [m.name for m in METRICS]
SHORT = {"duration": 0.3}


# ------------------------------------------------------------------------------------------------ axes


@pytest.mark.parametrize(
    ("text", "values", "kind"),
    [
        ("lanes.adrc.omega=50:600:12", tuple(range(50, 601, 50)), "linear"),
        ("plant.J=0.05:0.1:3", (0.05, 0.075, 0.1), "linear"),
        ("lanes.adrc.omega=1:3:3", (1, 2, 3), "linear"),
        ("lanes.adrc.omega=1:2:3", (1.0, 1.5, 2.0), "linear"),
        ("lanes.adrc.omega=10:1000:3:log", (10, 100, 1000), "log"),
        ("plant.J=0.01:1:3:log", (0.01, 0.1, 1.0), "log"),
        ("lanes.adrc.n_ext=1,2,3", (1, 2, 3), "list"),
        ("solver=ode1, ode5", ("ode1", "ode5"), "list"),
        ("plant.u_max=12,null", (12, None), "list"),
        ("lanes.adrc.omega=300", (300,), "list"),
        ('lanes.pd=[{"controller": "pd"}, null]', ({"controller": "pd"}, None), "list"),
    ],
)
def test_axis_forms(text: str, values: tuple[object, ...], kind: str) -> None:
    axis = parse_axis(text)
    assert axis.path == text.partition("=")[0]
    assert axis.kind == kind
    assert len(axis) == len(values)
    for got, want in zip(axis.values, values, strict=True):
        assert type(got) is type(want)
        assert got == (pytest.approx(want, rel=1e-12) if isinstance(want, float) else want)
    if kind != "list":  # range ends are exact
        assert axis.values[0] == values[0] and axis.values[-1] == values[-1]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("lanes.adrc.omega", "expected PATH=VALUES"),
        ("=1,2", "expected PATH=VALUES"),
        ("lanes.adrc.omega=", "no values"),
        ("lanes.adrc.omega=50:600", "not a range"),
        ("lanes.adrc.omega=50:600:12:lin", "not a range"),
        ("lanes.adrc.omega=50:600:1", "count '1' must be an integer >= 2"),
        ("lanes.adrc.omega=50:600:x", "count 'x'"),
        ("lanes.adrc.omega=a:600:3", "start 'a' is not a number"),
        ("lanes.adrc.omega=1:inf:3", "end 'inf' is not finite"),
        ("lanes.adrc.omega=0:600:3:log", "log range needs a > 0"),
        ("lanes.adrc.omega=1,,3", "empty item"),
        ("lanes.adrc.omega=[1,", "not a valid JSON list"),
        ("lanes.adrc.omega=[]", "empty"),
    ],
)
def test_axis_errors_name_axis_value_and_forms(text: str, needle: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_axis(text)
    msg = str(info.value)
    assert needle in msg
    assert msg.startswith("axis ")
    assert "a:b:n" in msg and "v1,v2" in msg  # the allowed forms
    path = text.partition("=")[0]
    if path and "=" in text:
        assert path in msg


@pytest.mark.parametrize(
    "text",
    ["lanes.adrc.omega=50:600:12", "plant.J=0.01:1:7:log", "lanes.adrc.n_ext=1,2,3", "solver=ode1, ode5",
     "lanes.adrc.omega=300", 'lanes.pd=[{"controller": "pd"}, null]', 'lanes.pd={"controller": "pd"}',
     "plant.u_max=12,null"],
)
def test_axis_size_counts_what_parse_axis_builds(text: str) -> None:
    path, spec = split_axis(text)
    assert axis_size(path, spec) == len(parse_axis(text))


@pytest.mark.parametrize(
    ("spec", "count"),
    [("1:2:100000000", 10**8), ("1:2:" + "9" * 30, 10**30 - 1), ("1:1000:10000000000:log", 10**10),
     (",".join(["1"] * 200_000), 200_000)],
)
def test_axis_size_counts_huge_axes_without_building_them(spec: str, count: int) -> None:
    # building any of these would take gigabytes (or, as the second, more memory than exists)
    assert axis_size("lanes.adrc.omega", spec) == count


def test_axis_size_refuses_a_count_too_long_to_be_a_number() -> None:
    spec = "1:2:" + "9" * 5000  # int() of it would raise Python's own digit limit
    with pytest.raises(ScenarioError, match=r"axis lanes\.adrc\.omega = '1:2:9999.*\(5004 characters\)': the count "
                                            r"has 5000 digits"):
        axis_size("lanes.adrc.omega", spec)
    with pytest.raises(ScenarioError, match="count .* must be an integer >= 2"):
        parse_axis_values("lanes.adrc.omega", spec)


def test_a_deeply_nested_json_axis_is_an_axis_error() -> None:
    spec = "[" * 100_000 + "]" * 100_000
    for parse in (axis_size, parse_axis_values):
        with pytest.raises(ScenarioError, match="not a valid JSON list"):
            parse("lanes.adrc.omega", spec)


def test_axis_value_invalid_on_its_own_names_the_axis() -> None:
    base = preset("C3", SHORT)
    with pytest.raises(ScenarioError, match=r"axis lanes\.adrc\.omega = -5: lanes\.adrc\.omega = -5"):
        Sweep(base, (parse_axis("lanes.adrc.omega=100,-5"),))
    with pytest.raises(ScenarioError, match=r"axis plant\.nope = 1: .*unknown field 'nope'"):
        Sweep(base, (parse_axis("plant.nope=1,2"),))
    with pytest.raises(ScenarioError, match=r"axis lanes\.adrc\.n_ext = 9"):
        Sweep(base, (parse_axis("lanes.adrc.n_ext=1,9"),))


# ------------------------------------------------------------------------------------------------ grid


def test_grid_order_size_and_input_columns() -> None:
    base = preset("C3", SHORT)
    sweep = Sweep(base, (parse_axis("lanes.adrc.omega=100:300:3"), parse_axis("lanes.adrc.n_ext=1,2")))
    assert sweep.shape == (3, 2) and sweep.n_configs == 6 and sweep.n_runs == 6
    assert [sweep.overrides(i) for i in range(6)] == [
        {"lanes.adrc.omega": w, "lanes.adrc.n_ext": n} for w in (100, 200, 300) for n in (1, 2)
    ]  # the first axis varies slowest
    cols = sweep.inputs()
    assert list(cols) == ["run", "lanes.adrc.omega", "lanes.adrc.n_ext"]
    assert cols["run"].tolist() == list(range(6))
    assert cols["lanes.adrc.omega"].tolist() == [100, 100, 200, 200, 300, 300]
    assert cols["lanes.adrc.n_ext"].dtype == np.int64
    sc = sweep.scenario(3)
    assert sc == with_overrides(base, {"lanes.adrc.omega": 200, "lanes.adrc.n_ext": 2})
    with pytest.raises(IndexError):
        sweep.overrides(6)


def test_no_axes_is_one_run_of_the_base() -> None:
    sweep = Sweep(preset("C3", SHORT))
    assert sweep.n_runs == 1 and sweep.overrides(0) == {} and sweep.scenario(0) == sweep.base


def test_swept_twice_and_samples_without_monte_carlo_are_refused() -> None:
    base = preset("C3", SHORT)
    with pytest.raises(ScenarioError, match="swept twice"):
        Sweep(base, (parse_axis("plant.J=0.05,0.1"),), parse_monte_carlo("plant.J=rel:0.1"), samples=2)
    with pytest.raises(ScenarioError, match="swept twice"):
        Sweep(base, (parse_axis('plant={"J": 0.05}'),), parse_monte_carlo("plant.J=rel:0.1"), samples=2)
    with pytest.raises(ScenarioError, match="need at least one Monte Carlo field"):
        Sweep(base, samples=5)
    with pytest.raises(ScenarioError, match="samples = 0"):
        Sweep(base, samples=0)


# ----------------------------------------------------------------------------------------- Monte Carlo


def test_monte_carlo_forms() -> None:
    fields = parse_monte_carlo("plant.J=rel:0.3, plant.f_c=abs:0.001,plant.f_v=normal:rel:0.2,plant.R=normal:abs:0.1")
    assert fields == (
        MonteCarloField("plant.J", "uniform", "rel", 0.3),
        MonteCarloField("plant.f_c", "uniform", "abs", 0.001),
        MonteCarloField("plant.f_v", "normal", "rel", 0.2),
        MonteCarloField("plant.R", "normal", "abs", 0.1),
    )
    assert parse_monte_carlo("plant.J=uniform:rel:0.3")[0] == MonteCarloField("plant.J", "uniform", "rel", 0.3)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("plant.J", "expected FIELD=SPREAD"),
        ("plant.J=0.3", "not a spread"),
        ("plant.J=relative:0.3", "not a spread"),
        ("plant.J=rel:x", "s = 'x' is not a number"),
        ("plant.J=rel:-0.1", "s must be finite and >= 0"),
        ("plant.J=normal:rel", "not a spread"),
        ("", "no fields"),
    ],
)
def test_monte_carlo_errors(text: str, needle: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_monte_carlo(text)
    assert needle in str(info.value)
    assert "rel:s" in str(info.value)


@pytest.mark.parametrize("path", ["lanes.adrc.n_ext", "plant.back_emf", "plant.nope"])
def test_monte_carlo_needs_a_real_field(path: str) -> None:
    with pytest.raises(ScenarioError, match=f"Monte Carlo {path}"):
        Sweep(preset("C3", SHORT), monte_carlo=parse_monte_carlo(f"{path}=rel:0.1"), samples=2)


def _mc(spec: str, samples: int, seed: int) -> Sweep:
    return Sweep(preset("C3", SHORT), (parse_axis("lanes.adrc.omega=100,200"),), parse_monte_carlo(spec),
                 samples=samples, seed=seed)


def test_monte_carlo_is_deterministic_per_seed_and_common_across_the_grid() -> None:
    a, b, c = _mc("plant.J=rel:0.3,plant.f_c=rel:0.5", 50, 1), _mc("plant.J=rel:0.3,plant.f_c=rel:0.5", 50, 1), \
        _mc("plant.J=rel:0.3,plant.f_c=rel:0.5", 50, 2)
    ia, ib, ic = a.inputs(), b.inputs(), c.inputs()
    assert list(ia) == ["run", "lanes.adrc.omega", "sample", "plant.J", "plant.f_c"]
    np.testing.assert_array_equal(ia["plant.J"], ib["plant.J"])
    assert not np.array_equal(ia["plant.J"], ic["plant.J"])
    # every grid point sees the same draws
    np.testing.assert_array_equal(ia["plant.J"][:50], ia["plant.J"][50:])
    assert ia["sample"].tolist() == list(range(50)) * 2
    # a field's draws do not depend on which other fields are drawn
    alone = _mc("plant.J=rel:0.3", 50, 1).inputs()["plant.J"]
    np.testing.assert_array_equal(alone, ia["plant.J"])
    # the overrides carry the same numbers, and the scenario uses them
    assert a.overrides(53) == {"lanes.adrc.omega": 200, "plant.J": ia["plant.J"][53], "plant.f_c": ia["plant.f_c"][53]}
    assert a.scenario(53).plant.J == ia["plant.J"][53]


def test_monte_carlo_spreads() -> None:
    base = preset("C3", SHORT).plant
    n = 4000
    rel = _mc("plant.J=rel:0.3", n, 3).inputs()["plant.J"][:n]
    assert np.all(np.abs(rel / base.J - 1) <= 0.3)
    assert np.max(rel) > base.J * 1.29 and np.min(rel) < base.J * 0.71  # fills the interval
    ab = _mc("plant.f_c=abs:0.001", n, 3).inputs()["plant.f_c"][:n]
    assert np.all(np.abs(ab - base.f_c) <= 0.001)
    nrel = _mc("plant.J=normal:rel:0.1", n, 3).inputs()["plant.J"][:n]
    assert np.mean(nrel) == pytest.approx(base.J, rel=0.01)
    assert np.std(nrel) == pytest.approx(0.1 * base.J, rel=0.05)
    nab = _mc("plant.R=normal:abs:0.2", n, 3).inputs()["plant.R"][:n]
    assert np.std(nab) == pytest.approx(0.2, rel=0.05)
    zero = _mc("plant.J=rel:0", 3, 3).inputs()["plant.J"]
    assert np.all(zero == base.J)


# --------------------------------------------------------------------------------------------- running


def test_results_equal_single_runs_in_any_chunking() -> None:
    sweep = Sweep(preset("C3", SHORT), (parse_axis("lanes.adrc.omega=100:400:3"), parse_axis("lanes.adrc.n_ext=1,3")),
                  parse_monte_carlo("plant.J=rel:0.3,plant.f_c=normal:rel:0.5"), samples=2, seed=7)
    seen: list[tuple[int, int]] = []
    res = run_sweep(sweep, chunk=5, progress=lambda done, total: seen.append((done, total)))
    assert seen == [(5, 12), (10, 12), (12, 12)]
    assert len(res) == 12 and res.invalid == {}
    assert list(res.lanes) == ["adrc", "mfc"] and res.lanes == {"adrc": "adrc", "mfc": "mfc"}
    cols = res.to_columns()
    for run in (0, 7, 11):
        single = simulate(sweep.scenario(run))
        for lane, lr in single.lanes.items():
            for m in METRIC_NAMES:
                assert cols[f"{lane}.{m}"][run] == pytest.approx(lr.metrics[m], rel=1e-9, abs=1e-12), (run, lane, m)
            assert cols[f"{lane}.status"][run] == "completed"
            assert math.isnan(cols[f"{lane}.diverged_at"][run])
    one = run_sweep(sweep, chunk=100).to_columns()
    for key, col in cols.items():
        if col.dtype == object:
            assert col.tolist() == one[key].tolist()
        else:
            np.testing.assert_array_equal(col, one[key])


def test_table_columns_and_arrow() -> None:
    sweep = Sweep(preset("C3", SHORT), (parse_axis("solver=ode4,ode5"),))
    res = run_sweep(sweep)
    names = res.column_names()
    assert names[:2] == ["run", "solver"]
    for lane in ("adrc", "mfc"):
        assert [f"{lane}.{m}" for m in METRIC_NAMES] + [f"{lane}.status", f"{lane}.diverged_at"] == [
            n for n in names if n.startswith(f"{lane}.")]
    table = res.to_arrow()
    assert table.num_rows == 2 and table.column_names == names
    assert table.column("solver").to_pylist() == ["ode4", "ode5"]
    assert table.column("adrc.status").to_pylist() == ["completed", "completed"]
    with pytest.raises(KeyError, match="no such column"):
        res.column("adrc.nope")


def test_best_worst_and_divergence() -> None:
    base = preset("C1-motor", {"duration": 0.5, "plant.u_max": None})
    sweep = Sweep(base, (parse_axis("lanes.mfc.alpha_hat=0.05,1,2,4"), parse_axis("lanes.adrc.omega=100,300")))
    res = run_sweep(sweep)
    status = res.column("mfc.status")
    assert status.tolist()[:2] == ["diverged", "diverged"]  # alpha_hat = 0.05 makes the F loop diverge
    assert set(status.tolist()[2:]) == {"completed"}
    assert 0 < res.column("mfc.diverged_at")[0] < 0.5
    assert res.failed_configs("mfc") == 2 and res.failed_configs("adrc") == 0
    iae = res.column("mfc.iae")
    ok = status == "completed"
    best, worst = res.best("mfc", "iae"), res.worst("mfc", "iae")
    assert best is not None and worst is not None
    assert best.value == np.min(iae[ok]) and worst.value == np.max(iae[ok])
    assert iae[best.runs[0]] == best.value
    assert best.axes == {k: v for k, v in sweep.overrides(best.runs[0]).items()}
    assert best.axes["lanes.mfc.alpha_hat"] != 0.05 and worst.axes["lanes.mfc.alpha_hat"] != 0.05
    mean, _, _ = res.grid("mfc", "iae")
    assert mean.shape == (4, 2) and np.all(np.isnan(mean[0]))
    adrc_best = res.best("adrc", "ise")
    assert adrc_best is not None and adrc_best.value == np.min(res.column("adrc.ise"))


def test_best_with_monte_carlo_ranks_the_mean_over_samples() -> None:
    sweep = Sweep(preset("C3", SHORT), (parse_axis("lanes.adrc.omega=100,400"),),
                  parse_monte_carlo("plant.J=rel:0.3"), samples=3, seed=1)
    res = run_sweep(sweep)
    per_config = res.column("adrc.iae").reshape(2, 3)
    best = res.best("adrc")
    assert best is not None
    assert best.value == pytest.approx(per_config.mean(axis=1).min(), rel=1e-15)
    assert best.runs in ((0, 1, 2), (3, 4, 5))
    assert best.low == per_config[best.config].min() and best.high == per_config[best.config].max()


def test_invalid_combinations_are_recorded_not_raised() -> None:
    base = preset("C3", {**SHORT, "lanes.adrc.omega": 100})
    # each value is valid with the base; ts = 0.01 with omega = 300 puts the Euler ESO past omega ts = 2
    sweep = Sweep(base, (parse_axis("ts=0.001,0.01"), parse_axis("lanes.adrc.omega=100,300")))
    res = run_sweep(sweep)
    assert list(res.invalid) == [3]
    assert "omega*ts >= 2" in res.invalid[3]
    assert res.column("adrc.status").tolist() == ["completed", "completed", "completed", "invalid"]
    assert res.column("mfc.status")[3] == "invalid" and math.isnan(res.column("mfc.iae")[3])
    assert set(STATUSES) >= set(res.column("adrc.status").tolist())


def test_a_lane_only_some_runs_have_is_absent_elsewhere() -> None:
    sweep = Sweep(preset("C3", SHORT), (Axis("lanes.mfc", (None, {"controller": "pd"})),))
    res = run_sweep(sweep)
    assert res.lanes == {"adrc": "adrc", "mfc": "pd"}
    assert res.column("mfc.status").tolist() == ["absent", "completed"]
    assert math.isnan(res.column("mfc.iae")[0]) and res.column("mfc.iae")[1] > 0
    assert res.to_arrow().column("lanes.mfc").to_pylist() == [None, '{"controller": "pd"}']


def test_parse_axis_values_is_parse_axis_without_the_path() -> None:
    assert parse_axis_values("ts", "0.001,0.002") == parse_axis("ts=0.001,0.002")


def test_monte_carlo_draws_out_of_range_are_invalid_runs() -> None:
    sweep = Sweep(preset("C3", {"duration": 0.1}), monte_carlo=parse_monte_carlo("plant.J=normal:rel:3"),
                  samples=12, seed=0)
    res = run_sweep(sweep)
    negative = [i for i, j in enumerate(sweep.inputs()["plant.J"]) if j <= 0]
    assert negative and sorted(res.invalid) == negative
    assert all(msg.startswith("plant.J = -") for msg in res.invalid.values())
    assert res.failed_configs("adrc") == 1 and res.best("adrc") is None  # one config, some samples invalid


# ----------------------------------------------------------------------------------------------- chunks


def _equal_tables(a: SweepResult, b: SweepResult) -> None:
    ca, cb = a.to_columns(), b.to_columns()
    assert list(ca) == list(cb)
    for key, col in ca.items():
        if col.dtype == object:
            assert col.tolist() == cb[key].tolist(), key
        else:
            assert col.dtype == cb[key].dtype, key
            np.testing.assert_array_equal(col, cb[key], err_msg=key)
    assert a.lanes == b.lanes and a.invalid == b.invalid


def mixed_sweep() -> Sweep:
    """16 runs, 8 configurations of 2 samples: runs 12-15 (ts = 0.01, omega = 300) are invalid, and the mfc lane
    is a pd controller where lanes.mfc is replaced, absent where it is null."""
    base = preset("C3", {**SHORT, "lanes.adrc.omega": 100})
    return Sweep(base, (parse_axis("ts=0.001,0.01"), parse_axis("lanes.adrc.omega=100,300"),
                        Axis("lanes.mfc", (None, {"controller": "pd"}))),
                 parse_monte_carlo("plant.J=rel:0.3"), samples=2, seed=3)


def test_chunks_assembled_in_any_order_are_the_sweep() -> None:
    sweep = mixed_sweep()
    whole = run_sweep(sweep, chunk=sweep.n_runs)
    assert whole.lanes == {"adrc": "adrc", "mfc": "pd"} and sorted(whole.invalid) == [12, 13, 14, 15]
    assert chunk_bounds(sweep.n_runs, 3)[-1] == (15, 16)
    bounds = chunk_bounds(sweep.n_runs, 2)
    assert bounds[:2] == [(0, 2), (2, 4)] and sum(b - a for a, b in bounds) == 16
    parts = [run_chunk(sweep, a, b, parallel=False) for a, b in bounds]
    first = parts[0]  # lanes.mfc = null: no mfc lane here; the next part brings it
    assert (first.start, first.stop, len(first)) == (0, 2, 2) and first.lanes == {"adrc": "adrc"}
    assert first.metrics["adrc"].shape == (2, len(METRIC_NAMES))
    assert parts[-1].lanes == {} and parts[-1].invalid.keys() == {14, 15}
    for order in (parts, parts[::-1], [parts[i] for i in np.random.default_rng(0).permutation(len(parts))]):
        _equal_tables(assemble(sweep, order), whole)


def test_a_cancelled_sweeps_parts_are_its_table_with_the_other_runs_cancelled() -> None:
    sweep = mixed_sweep()
    whole = run_sweep(sweep, chunk=sweep.n_runs)
    assert whole.not_run is None and whole.done == 16 and whole.cancelled_configs("adrc") == 0
    bounds = chunk_bounds(sweep.n_runs, 2)
    kept = [run_chunk(sweep, *bounds[i]) for i in (6, 0, 3)]  # finished in any order; 12, 13 are invalid
    got = assemble(sweep, kept, cancelled=True)
    ran = [0, 1, 6, 7, 12, 13]
    assert got.not_run is not None and np.flatnonzero(~got.not_run).tolist() == ran and got.done == 6
    assert got.lanes == whole.lanes and got.invalid == {12: whole.invalid[12], 13: whole.invalid[13]}
    a, b = got.to_columns(), whole.to_columns()
    assert list(a) == list(b)
    other = got.not_run
    for key, col in b.items():
        if col.dtype == object:
            assert a[key][ran].tolist() == col[ran].tolist(), key
        else:
            np.testing.assert_array_equal(a[key][ran], col[ran], err_msg=key)
        if key.endswith(".status"):
            assert set(a[key][other]) == {"cancelled"}
        elif key not in whole.inputs:
            assert np.isnan(a[key][other]).all(), key
    # per configuration (2 samples each): those with a run not done have no value and are not counted failed
    done_configs = [0, 3, 6]
    for lane in whole.lanes:
        mean, _, _ = got.grid(lane, "iae")
        want, _, _ = whole.grid(lane, "iae")
        flat, want_flat = mean.reshape(-1), want.reshape(-1)
        np.testing.assert_array_equal(flat[done_configs], want_flat[done_configs])
        assert np.isnan(np.delete(flat, done_configs)).all()
        assert got.cancelled_configs(lane) == 5
        status = whole.status[lane].reshape(8, 2)[done_configs]
        assert got.failed_configs(lane) == int(np.any(status != 0, axis=1).sum())
    # half a configuration: a failed sample makes it failed, else a sample not run makes it cancelled, never both
    half = assemble(sweep, [run_chunk(sweep, 2, 3), run_chunk(sweep, 12, 13)], cancelled=True)  # 12 is invalid
    assert half.column("adrc.status")[[2, 3, 12, 13]].tolist() == ["completed", "cancelled", "invalid", "cancelled"]
    assert half.failed_configs("adrc") == 1 and half.cancelled_configs("adrc") == 7
    assert np.isnan(half.grid("adrc", "iae")[0]).all()  # no configuration has all its samples
    # the table read back says the same; runs are still refused twice
    back = SweepResult.from_columns(sweep, got.to_arrow().to_pydict(), got.lanes)
    assert back.not_run is not None and (back.not_run == got.not_run).all() and back.done == 6
    with pytest.raises(ValueError, match="given twice"):
        assemble(sweep, [*kept, kept[0]], cancelled=True)
    empty = assemble(sweep, [], cancelled=True)
    assert empty.done == 0 and empty.lanes == {} and list(empty.to_columns()) == list(whole.inputs)


def test_sweeps_and_parts_survive_pickling() -> None:
    sweep = Sweep(preset("C3", SHORT), (parse_axis("lanes.adrc.omega=100,200"),),
                  parse_monte_carlo("plant.J=normal:rel:0.2,plant.f_c=rel:0.5"), samples=500, seed=11)
    blob = pickle.dumps(sweep)
    assert len(blob) < 20_000  # the draws are made again from the seed, not carried
    again = pickle.loads(blob)
    assert again == sweep and again.n_runs == 1000
    for key, col in sweep.inputs().items():
        np.testing.assert_array_equal(again.inputs()[key], col)
    assert again.scenario(777) == sweep.scenario(777)
    part = run_chunk(again, 998, 1000)
    back = pickle.loads(pickle.dumps(part))
    np.testing.assert_array_equal(back.metrics["adrc"], part.metrics["adrc"])
    assert back.lanes == part.lanes and back.start == 998


def test_assemble_refuses_gaps_and_overlaps() -> None:
    sweep = Sweep(preset("C3", SHORT), (parse_axis("lanes.adrc.omega=100:300:3"),))
    a, b, c = (run_chunk(sweep, i, i + 1) for i in range(3))
    with pytest.raises(ValueError, match=r"runs 1\.\.2 are missing"):
        assemble(sweep, [a, c])
    with pytest.raises(ValueError, match="given twice"):
        assemble(sweep, [a, b, b, c])
    with pytest.raises(ValueError, match=r"runs 2\.\.3 are missing"):
        assemble(sweep, [a, b])
    with pytest.raises(IndexError):
        run_chunk(sweep, 2, 4)
    with pytest.raises(ScenarioError, match="chunk = 0"):
        chunk_bounds(3, 0)


def test_a_result_comes_back_from_its_table() -> None:
    base = preset("C3", {**SHORT, "lanes.adrc.omega": 100})
    sweep = Sweep(base, (parse_axis("ts=0.001,0.01"), parse_axis("lanes.adrc.omega=100,300")))
    res = run_sweep(sweep)
    table = res.to_arrow()
    back = SweepResult.from_columns(sweep, table.to_pydict(), res.lanes)
    assert back.invalid == {3: "invalid scenario"} and back.lanes == res.lanes
    for key, col in res.to_columns().items():
        if col.dtype == object:
            assert back.column(key).tolist() == col.tolist()
        else:
            np.testing.assert_array_equal(back.column(key), col)
    for got, want in zip(back.grid("adrc", "iae"), res.grid("adrc", "iae"), strict=True):
        np.testing.assert_array_equal(got, want)

"""``pm1r reproduce --out``: the report, the paper's figures and the data files, checked against independent runs.

The whole command runs once per module (``full``); what it wrote is compared with ``independent``, the
same presets simulated here by ``simulate()`` on their own, never with numbers copied from an earlier run.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import struct
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.colors import to_hex, to_rgb
from matplotlib.lines import Line2D
from PIL import Image
from support import recorded_lanes

import sim_core
from server.cli import main, report
from server.cli import reproduce as cli
from sim_core import paper

ROOT = Path(__file__).resolve().parents[2]
LANE_COLORS = {"adrc": "#1f77b4", "mfc": "#ff7f0e"}  # web/style.css --adrc, --mfc
# the paper's Figs. 4-9 as its captions describe them: case and which signals
PAPER_FIGURES = {4: ("C1", "output"), 5: ("C1", "control"), 6: ("C2", "output"), 7: ("C2", "control"),
                 8: ("C3", "output"), 9: ("C3", "control")}
TIME_PNGS = ({f"fig{n}.png" for n in PAPER_FIGURES} | {f"fig{n}-motor.png" for n in PAPER_FIGURES}
             | {f"disturbance-{case}.png" for case in paper.CASES})  # report.figures: signals over time
PNGS = TIME_PNGS | {f"frequency-{case}.png" for case in paper.CASES}  # and the linearised loops' figures
SIGNAL_COLUMNS = {"lane", "t", "q_ref", "q", "y", "u", "e", "d_hat", "d_true", "qm", "dqm"}
IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)\s]+)\)")
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def full(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """``pm1r reproduce --json --out DIR``, once: the directory and the JSON it printed."""
    out = tmp_path_factory.mktemp("reproduce") / "results"
    code, printed, err = _run(["reproduce", "--json", "--out", str(out)])
    assert code == 0, err
    return out, json.loads(printed)


@pytest.fixture(scope="module")
def independent() -> dict[str, sim_core.Result]:
    """Each case simulated here, on its own."""
    return {name: sim_core.simulate(sim_core.preset(name)) for name in paper.CASES}


@pytest.fixture(scope="module")
def verdicts(independent: dict[str, sim_core.Result]) -> list[paper.Verdict]:
    extended = {name: sim_core.simulate(sim_core.preset(name, overrides={"lanes.adrc.n_ext": 3}))
                for name in ("C3", "C3-motor")}
    return paper.evaluate_all(independent, extended)


def lane_of(result: sim_core.Result, controller: str) -> sim_core.LaneResult:
    (lane,) = [lane for lane in result.lanes.values() if lane.controller == controller]
    return lane


# --------------------------------------------------------------------------------------------- files


def test_out_writes_every_file(full: tuple[Path, dict[str, Any]]) -> None:
    out, _ = full
    data = {"reproduce.json"} | {f"{c}.{ext}" for c in paper.CASES for ext in ("csv", "rrd")}
    assert {p.name for p in out.iterdir()} == data | PNGS | {"report.md"}


def test_report_only_writes_the_report_and_its_figures(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                                        independent: dict[str, sim_core.Result],
                                                        verdicts: list[paper.Verdict]) -> None:
    """As for docs/reproduce: report.md and the figures, no data files (on case C1 alone, to be quick)."""
    c1 = ({"C1": independent["C1"]}, [v for v in verdicts if v.preset == "C1"])
    monkeypatch.setattr(cli, "reproduce", lambda: c1)
    out = tmp_path / "docs"
    code, _, err = _run(["reproduce", "--report-only", "--out", str(out)])
    assert code == 0, err
    assert {p.name for p in out.iterdir()} == {"fig4.png", "fig5.png", "disturbance-C1.png", "frequency-C1.png",
                                               "report.md"}
    text = (out / "report.md").read_text()
    assert "## Data" not in text and ".csv" not in text and ".rrd" not in text
    assert [target for _, target in IMAGE.findall(text)] == ["fig4.png", "fig5.png", "disturbance-C1.png",
                                                             "frequency-C1.png"]
    assert not LINK.findall(text)


def test_report_only_needs_out(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "--report-only"]) == 2
    assert "--report-only" in capsys.readouterr().err


def test_json_and_data_files_are_the_independent_runs(full: tuple[Path, dict[str, Any]],
                                                      independent: dict[str, sim_core.Result],
                                                      verdicts: list[paper.Verdict]) -> None:
    out, printed = full
    written = json.loads((out / "reproduce.json").read_text())
    assert written == printed
    for name, result in independent.items():
        for ctrl in ("adrc", "mfc"):
            metrics = lane_of(result, ctrl).metrics
            assert written["cases"][name][ctrl] == {k: metrics[k] for k in ("iae", "ise", "iae_true")}
        with (out / f"{name}.csv").open(newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader)
            assert SIGNAL_COLUMNS <= set(header)
            assert sum(1 for _ in reader) == 2 * 10_000
        assert recorded_lanes(out / f"{name}.rrd") == {"adrc", "mfc"}  # one recording per case, both lanes
    assert written["claims"] == [v.to_data() for v in verdicts]


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", f"{path.name} is not a PNG"
    width, height = struct.unpack(">II", head[16:24])
    return width, height


def _near(rgb: np.ndarray[Any, Any], color: str, tol: float = 0.05) -> int:
    """Pixels within ``tol`` (per channel, 0..1) of a colour."""
    return int(np.all(np.abs(rgb - np.array(to_rgb(color))) < tol, axis=-1).sum())


@pytest.mark.parametrize("name", sorted(PNGS))
def test_png_is_a_sensible_image_in_the_lane_colours(full: tuple[Path, dict[str, Any]], name: str) -> None:
    path = full[0] / name
    width, height = _png_size(path)
    assert 600 <= width <= 1600 and 300 <= height <= 1200, (width, height)
    assert 5_000 < path.stat().st_size <= 100_000  # modest, yet not blank
    with Image.open(path) as image:
        image.load()
        assert image.size == (width, height)
        rgb = np.asarray(image.convert("RGB"), dtype=float) / 255.0
    assert _near(rgb, "#ffffff") > 0.5 * width * height  # a white page with lines on it
    for lane, color in LANE_COLORS.items():
        # where the lanes coincide one hides the other: its legend handle and edges still show its colour
        assert _near(rgb, color) > 20, f"{name}: no line in {lane}'s colour {color}"


# ----------------------------------------------------------------------------------------- report.md


def _tables(text: str) -> dict[tuple[str, str], list[str]]:
    """Table II rows of report.md by (case, index key): the cells after the index."""
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 8 and cells[0] in paper.CASES:
            key = cells[1].split()[0].lower()
            assert (cells[0], key) not in rows, f"two rows for {cells[0]} {key}"
            rows[(cells[0], key)] = cells[2:]
    return rows


def test_report_table_is_the_independent_runs_beside_table_ii(full: tuple[Path, dict[str, Any]],
                                                               independent: dict[str, sim_core.Result]) -> None:
    rows = _tables((full[0] / "report.md").read_text())
    assert set(rows) == {(c, k) for c in paper.CASES for k in ("iae", "ise", "iae_true")}
    for (case, key), cells in rows.items():
        for i, ctrl in enumerate(("adrc", "mfc")):
            ours, reported, rel = cells[3 * i: 3 * i + 3]
            value = lane_of(independent[case], ctrl).metrics[key]
            assert math.isclose(float(ours), value, rel_tol=1e-3), (case, key, ctrl, ours, value)
            paper_value = paper.TABLE_II[case.split("-")[0]][ctrl].get(key)
            if paper_value is None:
                assert reported == rel == "-"
                continue
            assert float(reported) == paper_value
            assert rel.endswith("%")
            assert math.isclose(float(rel[:-1]) / 100, (value - paper_value) / paper_value, abs_tol=1e-3)


def test_report_states_each_claim_as_the_independent_checks_find_it(full: tuple[Path, dict[str, Any]],
                                                                   verdicts: list[paper.Verdict]) -> None:
    text = (full[0] / "report.md").read_text()
    claims = [line for line in text.splitlines() if line.startswith("- ") and "the paper's claim" in line]
    assert len(claims) == len(verdicts) == 12
    for line, v in zip(claims, verdicts, strict=True):
        assert line.startswith(f"- {v.preset}: ") and f"*{v.claim}*" in line
        assert ("**holds**" if v.holds else "**does not hold**") in line
        assert v.detail in line
    assert f"{sum(v.holds for v in verdicts)} of 12 claim checks hold" in text


def test_report_gives_the_settings_used(full: tuple[Path, dict[str, Any]]) -> None:
    text = (full[0] / "report.md").read_text()
    c1, c2 = sim_core.preset("C1"), sim_core.preset("C2-motor")
    for path, value in (("ts", c1.ts), ("plant.J", c1.plant.J), ("plant.R", c1.plant.R),
                        ("lanes.adrc.omega", c1.lanes["adrc"].omega), ("plant.u_max", c1.plant.u_max)):
        (line,) = [row for row in text.splitlines() if row.startswith(f"| `{path}` |")]
        assert float(line.split("|")[2]) == value
    (line,) = [row for row in text.splitlines() if row.startswith("| `disturbance.amplitude` |")]
    assert [float(c) for c in line.split("|")[2:8]] == [0, 10, 0.05, 0, 10, 0.05]  # C1 C2 C3, then -motor
    assert c2.disturbance.amplitude == 10 and "`lanes.adrc.n_ext = 3`" in text


def test_every_embedded_image_and_link_exists(full: tuple[Path, dict[str, Any]]) -> None:
    out = full[0]
    text = (out / "report.md").read_text()
    images = [target for _, target in IMAGE.findall(text)]
    assert set(images) == PNGS  # every figure, each once
    assert len(images) == len(PNGS)
    links = LINK.findall(text)
    assert {"reproduce.json", "C1.csv", "C3-motor.rrd"} <= set(links)
    for target in images + links:
        assert not Path(target).is_absolute() and (out / target).is_file(), target


def test_committed_report_and_docs_embed_files_that_exist() -> None:
    docs = ROOT / "docs" / "reproduce"
    text = (docs / "report.md").read_text()
    assert {target for _, target in IMAGE.findall(text)} == PNGS
    for _, target in IMAGE.findall(text):
        assert (docs / target).is_file()
    page = (ROOT / "docs" / "reproduce.md").read_text()  # the docs page on the reproduction, beside the report
    used = [t for _, t in IMAGE.findall(page) + [("", t) for t in LINK.findall(page)] if t.startswith("reproduce/")]
    assert "reproduce/report.md" in used and len(used) >= 3
    for target in used:
        assert (ROOT / "docs" / target).is_file(), target
    assert "docs/reproduce/report.md" in LINK.findall((ROOT / "README.md").read_text())


# ------------------------------------------------------------------------------------------- figures


def _lines(fig: Any) -> dict[str, Line2D]:
    out: dict[str, Line2D] = {}
    for ax in fig.axes:
        for line in ax.get_lines():
            gid = line.get_gid()
            if gid is not None:
                assert gid not in out, f"two lines with gid {gid}"
                out[gid] = line
    return out


def test_the_figures_are_the_papers_figs_4_to_9_in_both_readings() -> None:
    specs = {spec.file: spec for spec in report.figures(paper.CASES)}
    assert set(specs) == TIME_PNGS
    for n, (case, kind) in PAPER_FIGURES.items():
        for file, preset in ((f"fig{n}.png", case), (f"fig{n}-motor.png", f"{case}-motor")):
            spec = specs[file]
            assert (spec.preset, spec.kind, spec.number) == (preset, kind, n)
            assert spec.title.startswith(f"Fig. {n}. {case}: {kind} signals in the case of")
    for case in paper.CASES:
        assert (specs[f"disturbance-{case}.png"].preset, specs[f"disturbance-{case}.png"].kind) == (case,
                                                                                                  "disturbance")


@pytest.mark.parametrize("file", sorted(TIME_PNGS))
def test_figure_plots_the_simulated_signals(file: str, independent: dict[str, sim_core.Result]) -> None:
    (spec,) = [s for s in report.figures(paper.CASES) if s.file == file]
    result = independent[spec.preset]
    fig = report.draw(spec, result)
    lines = _lines(fig)
    expected = {"output": {"q_ref", "adrc/y", "mfc/y"}, "control": {"adrc/u", "mfc/u", "u_max", "u_min"},
                "disturbance": {f"{lane}/{s}" for lane in ("adrc", "mfc") for s in ("d_hat", "d_true")}}[spec.kind]
    if spec.kind == "disturbance" and result.scenario.disturbance.kind == "sine":  # the sensor's y'' moves: d_total
        expected |= {"adrc/d_total", "mfc/d_total"}
    assert set(lines) == expected
    for gid, line in lines.items():
        if gid in ("u_max", "u_min"):
            level = 12.0 if gid == "u_max" else -12.0  # plant.u_max of the presets
            assert list(line.get_ydata()) == [level, level]
            continue
        lane, _, signal = gid.rpartition("/")
        sig = result.lanes[lane or "adrc"].signals
        assert sig is not None
        assert np.array_equal(np.asarray(line.get_xdata()), sig["t"]), gid
        assert np.array_equal(np.asarray(line.get_ydata()), sig[signal]), gid
        if lane and signal != "d_true" and signal != "d_total":
            assert to_hex(line.get_color()) == LANE_COLORS[lane], gid
    for ax in fig.axes:
        assert ax.get_xlim() == (0.0, result.scenario.duration)  # the whole horizon
    assert fig.axes[-1].get_xlabel() == "t [s]"
    unit = {"output": "[rad]", "control": "[V]", "disturbance": "[rad/s²]"}[spec.kind]
    assert all(unit in ax.get_ylabel() for ax in fig.axes)
    assert fig.get_suptitle().startswith(spec.title) and spec.preset in fig.get_suptitle()


def test_saved_figure_is_the_drawn_figure(full: tuple[Path, dict[str, Any]], independent: dict[str, sim_core.Result],
                                          tmp_path: Path) -> None:
    """The command's PNGs are these Figures, drawn from the independent runs: the same bytes."""
    for spec in report.figures(paper.CASES):
        if spec.file in ("fig6.png", "fig9-motor.png", "disturbance-C3.png"):
            path = tmp_path / spec.file
            report.save_figure(report.draw(spec, independent[spec.preset]), path)
            assert path.read_bytes() == (full[0] / spec.file).read_bytes(), spec.file


def test_robust_limits_keep_the_bulk_in_view() -> None:
    calm = np.sin(np.linspace(0.0, 20.0, 2000))
    lo, hi, clipped = report.robust_limits([calm])
    assert not clipped and lo < -1.0 and hi > 1.0
    spiked = calm.copy()
    spiked[1] = 1e7  # a derivative estimator at a jump of the sensor
    lo, hi, clipped = report.robust_limits([spiked, np.full(5, np.nan)])
    assert clipped and -1.5 < lo < -0.9 and 0.9 < hi < 1.5

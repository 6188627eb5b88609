"""The reproduction report: the paper's Figures 4-9 redrawn from this project's runs, each case's disturbance
estimate against the truth, and ``report.md`` (settings, Table II beside the paper's, the claims, the figures).

Figures are matplotlib ``Figure`` objects on the Agg canvas (no pyplot, no display, no global state), so a caller
can look at one before it is saved. Lanes have the dashboard's colours (``recording.blueprint.lane_colors``: ADRC
blue, MFC orange). Every line that plots a signal carries ``gid = "<lane>/<signal>"`` (the reference: ``"q_ref"``)
and the simulated samples themselves as its data, not a decimated copy.

The paper's text keeps only the captions of its figures (``sim_core.paper.FIGURES``), so each figure draws what
its caption names: "output signals" are q_ref and each controller's measured output y (the link or motor angle
plus the output disturbance: what the controller is asked to bring to q_ref), "control signals" each controller's
applied voltage u with the saturation limits, both over the whole horizon. Every figure is drawn for both
readings (link angle as output, the paper as printed: ``fig4.png``; motor angle: ``fig4-motor.png``).
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray
from PIL import Image
from pydantic import BaseModel

import sim_core
from sim_core import paper
from sim_core.controllers import CONTROLLERS

from ..recording.blueprint import lane_colors

REF_COLOR = "#444b57"  # the dashboard's reference line
LIMIT_COLOR = "#d62728"  # the dashboard's saturation limits
TRUE_COLOR = "#1b2330"  # the true disturbance (dashed)
TOTAL_COLOR = "#d3d8de"  # d_total (a wide light band under the estimate)
SIZE = (7.2, 3.4)  # [in] output and control figures
DPI = 110
PNG_COLORS = 128
ROBUST_SPAN = 0.5  # the view keeps to the 1st-99th percentiles when they span less than this share of the data
LANE_TITLE = {"adrc": "ADRC", "mfc": "MFC", "pd": "PD"}
INDICES = ("iae", "ise", "iae_true")
INDEX_LABEL = {"iae": "IAE", "ise": "ISE", "iae_true": "IAE_true"}
SKIP_SETTINGS = ("name", "description")
TITLE = ("Model-Free Control or Active Disturbance Rejection Control? On Different Approaches for Attenuating the "
         "Perturbation")


@dataclass(frozen=True)
class ReportFigure:
    """One figure of the report: its file name, the preset it draws, what it plots and its title."""

    file: str
    preset: str
    kind: str  # "output", "control" or "disturbance"
    title: str
    number: int | None = None  # the paper's figure number (None: not in the paper)

    @property
    def alt(self) -> str:
        """The image's text in the report."""
        if self.kind == "frequency":
            return f"{self.preset}: the linearised loops' disturbance rejection and loop gain"
        if self.number is None:
            return f"{self.preset}: disturbance estimates vs the true lumped disturbance"
        return f"{self.title} ({paper.reading_of(self.preset)} reading: {self.preset})"


def figures(presets: Iterable[str]) -> list[ReportFigure]:
    """The figures for these presets of ``paper.CASES``: Figs. 4-9 per reading, then one disturbance figure each."""
    names = [name for name in paper.CASES if name in set(presets)]
    out = []
    for reading, cases in paper.READINGS.items():
        by_case = {paper.PAPER_CASE[name]: name for name in cases if name in names}
        suffix = "" if reading == "link" else f"-{reading}"
        for fig in paper.FIGURES:
            if fig.case in by_case:
                out.append(ReportFigure(f"fig{fig.number}{suffix}.png", by_case[fig.case], fig.signals,
                                        f"Fig. {fig.number}. {fig.caption}", fig.number))
    for name in names:
        out.append(ReportFigure(f"disturbance-{name}.png", name, "disturbance",
                                f"{paper.PAPER_CASE[name]}: disturbance estimates vs the true lumped disturbance "
                                "(not in the paper)"))
    return out


def frequency_figures(presets: Iterable[str]) -> list[ReportFigure]:
    """One figure of the linearised loops (``sim_core.analysis``) per preset of ``paper.CASES``."""
    return [ReportFigure(f"frequency-{name}.png", name, "frequency",
                         f"{name}: the linearised loops in the frequency domain (not in the paper)")
            for name in paper.CASES if name in set(presets)]


# --------------------------------------------------------------------------------------------- figures


def _signals(lane: sim_core.LaneResult) -> dict[str, NDArray[np.float64]]:
    if lane.signals is None:
        raise ValueError(f"lane {lane.name!r} has no signals: the report needs simulate(), not keep_signals=False")
    return lane.signals


def _subtitle(result: sim_core.Result) -> str:
    name = result.scenario.name
    reading = paper.reading_of(name) if name in paper.CASES else None
    return f"pm1r, {name}: " + (paper.READING_TEXT[reading] if reading else result.scenario.plant.output)


def _new(title: str, result: sim_core.Result, rows: int = 1, height: float = SIZE[1]) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(SIZE[0], height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axs = list(fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0])
    fig.suptitle(f"{title}\n{_subtitle(result)}", fontsize=9.5)
    for ax in axs:
        ax.grid(True, color="#e6e8ec", lw=0.6)
        ax.set_xlim(0.0, result.scenario.duration)
        ax.tick_params(labelsize=8)
    axs[-1].set_xlabel("t [s]", fontsize=8.5)
    return fig, axs


def _legend(ax: Axes) -> None:
    """The legend in one row above the axes, right-aligned, where it hides no data."""
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=4, fontsize=7.5, frameon=False, borderaxespad=0.1,
              handlelength=2.4)


def _widths(n: int, narrowest: float) -> list[float]:
    """Line widths of n overlaid lanes, the first widest: where the lanes coincide, each still shows."""
    return [narrowest + 1.0 * (n - 1 - i) for i in range(n)]


def _label(lane: sim_core.LaneResult) -> str:
    return LANE_TITLE.get(lane.name, lane.name)


def output_figure(result: sim_core.Result, title: str) -> Figure:
    """q_ref and each lane's measured output y [rad] over the horizon, lanes overlaid."""
    fig, (ax,) = _new(title, result)
    colors = lane_colors(result.scenario)
    for (name, lane), lw in zip(result.lanes.items(), _widths(len(result.lanes), 1.2), strict=True):
        sig = _signals(lane)
        ax.plot(sig["t"], sig["y"], color=colors[name], lw=lw, label=f"{_label(lane)} y", gid=f"{name}/y")
    first = _signals(next(iter(result.lanes.values())))  # every lane has the same reference
    ax.plot(first["t"], first["q_ref"], color=REF_COLOR, lw=1.1, ls="--", label="q_ref", gid="q_ref", zorder=3)
    ax.set_ylabel("q_ref, y [rad]", fontsize=8.5)
    _legend(ax)
    return fig


def control_figure(result: sim_core.Result, title: str) -> Figure:
    """Each lane's applied (saturated) voltage u [V] over the horizon, lanes overlaid, with the +-u_max limits."""
    fig, (ax,) = _new(title, result)
    colors = lane_colors(result.scenario)
    for (name, lane), lw in zip(result.lanes.items(), _widths(len(result.lanes), 0.9), strict=True):
        sig = _signals(lane)
        ax.plot(sig["t"], sig["u"], color=colors[name], lw=lw, label=f"{_label(lane)} u",
                gid=f"{name}/u")
    u_max = result.scenario.plant.u_max
    if u_max is not None:
        ax.axhline(u_max, color=LIMIT_COLOR, lw=0.8, ls=":", label=f"±{u_max:g} V", gid="u_max")
        ax.axhline(-u_max, color=LIMIT_COLOR, lw=0.8, ls=":", gid="u_min")
        ax.set_ylim(-1.12 * u_max, 1.12 * u_max)
    ax.set_ylabel("u [V]", fontsize=8.5)
    _legend(ax)
    return fig


def robust_limits(arrays: Sequence[NDArray[np.float64]]) -> tuple[float, float, bool]:
    """y limits for these signals and whether they clip them: the whole range, or the 1st-99th percentiles when
    the extremes lie far outside the bulk (a derivative estimator's spike at a jump of the sensor), like the
    dashboard's disturbance chart."""
    values = np.concatenate([a[np.isfinite(a)] for a in arrays] + [np.zeros(0)])
    if values.size == 0:
        return -1.0, 1.0, False
    lo, hi = float(values.min()), float(values.max())
    clipped = False
    if values.size >= 20:
        p_lo, p_hi = (float(v) for v in np.percentile(values, [1.0, 99.0]))
        if p_hi - p_lo < ROBUST_SPAN * (hi - lo):
            lo, hi, clipped = p_lo, p_hi, True
    pad = (hi - lo) * 0.08 or abs(hi) * 0.1 or 1.0
    return lo - pad, hi + pad, clipped


def disturbance_figure(result: sim_core.Result, title: str) -> Figure:
    """One panel per lane with an estimator: its estimate d_hat, the true lumped disturbance d_true = q'' - b_hat u
    and, where they differ, d_total (d_true plus the output disturbance's y''), all in rad/s^2."""
    lanes = [lane for lane in result.lanes.values() if lane.controller != "pd"]
    fig, axs = _new(title, result, rows=max(1, len(lanes)), height=1.2 + 2.0 * max(1, len(lanes)))
    colors = lane_colors(result.scenario)
    for ax, lane in zip(axs, lanes, strict=False):
        sig = _signals(lane)
        t, name = sig["t"], lane.name
        shown = [sig["d_hat"], sig["d_true"]]
        if not np.array_equal(sig["d_total"], sig["d_true"]):
            ax.plot(t, sig["d_total"], color=TOTAL_COLOR, lw=4.5, solid_capstyle="butt",
                    label=r"$d_{total}$ = d + output disturbance's y''", gid=f"{name}/d_total")
            shown.append(sig["d_total"])
        ax.plot(t, sig["d_hat"], color=colors[name], lw=2.0, label=rf"{_label(lane)} estimate $\hat{{d}}$",
                gid=f"{name}/d_hat")
        ax.plot(t, sig["d_true"], color=TRUE_COLOR, lw=0.9, ls="--", label=r"true lumped d = q'' $-\ \hat{b}$ u",
                gid=f"{name}/d_true", zorder=4)
        lo, hi, clipped = robust_limits(shown)
        ax.set_ylim(lo, hi)
        if clipped:
            k = int(np.nanargmax(np.abs(sig["d_hat"])))
            note = rf"view: 1st-99th percentile; $\hat{{d}}$ reaches {sig['d_hat'][k]:.3g} at t = {t[k]:.3g} s"
            ax.text(0.01, 0.03, note, transform=ax.transAxes, fontsize=7, color=REF_COLOR,
                    bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "none", "pad": 1.5})
        ax.set_ylabel(f"{_label(lane)} [rad/s²]", fontsize=8.5)
        _legend(ax)
    return fig


FREQUENCY_POINTS = 400
SAT_NOTE = 0.01  # a lane saturated in more than this share of its samples is said not to be described


def frequency_figure(result: sim_core.Result, title: str) -> Figure:
    """|e| per unit of the disturbance where it enters (the output, for C1 that has none) and the loop gain |L|,
    each lane in its colour (``gid`` "<lane>/e_dist", "<lane>/loop_gain"), the disturbance's frequencies marked;
    a lane whose run saturated is said not to be described by the linear view."""
    from server.services.disturbance_markers import disturbance_input, disturbance_markers
    from sim_core.analysis import analyze, default_omega

    sc = result.scenario
    dist = disturbance_input(sc) or "output_disturbance"
    a = analyze(sc, default_omega(sc.ts, FREQUENCY_POINTS), inputs=[dist], outputs=["e"])
    fig, axs = _new(title, result, rows=2, height=5.2)
    colors = lane_colors(sc)
    notes = []
    for name, la in a.lanes.items():
        color = colors[name]
        m = la.margins
        pm = "-" if m.phase_margin_deg is None else f"{m.phase_margin_deg:.0f}°"
        label = f"{LANE_TITLE.get(la.controller, name)}: {'stable' if la.stable else 'unstable'}, PM {pm}"
        axs[0].loglog(la.omega_rad_s, la.response(dist, "e").magnitude, color=color, label=label,
                      gid=f"{name}/e_dist")
        axs[1].loglog(la.omega_rad_s, la.loop_gain.magnitude, color=color, gid=f"{name}/loop_gain")
        sat = result.lanes[name].metrics.get("sat_frac", 0.0)
        if sat > SAT_NOTE:
            notes.append(f"{LANE_TITLE.get(la.controller, name)} saturated {100 * sat:.0f}%")
    for mk in disturbance_markers(sc):
        for ax in axs:
            ax.axvline(mk["frequency_rad_s"], color=LIMIT_COLOR, lw=0.8, alpha=0.6)
    axs[1].axhline(1.0, color=REF_COLOR, lw=0.6, ls="--")
    axs[0].set_ylabel(f"|e| per unit of {dist}", fontsize=8.5)
    axs[1].set_ylabel("loop gain |L|", fontsize=8.5)
    axs[1].set_xlabel("omega [rad/s]")
    if notes:
        axs[0].text(0.01, 0.03, "linear view does not describe this run: " + ", ".join(notes),
                    transform=axs[0].transAxes, fontsize=7, color=LIMIT_COLOR,
                    bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "none", "pad": 1.5})
    for ax in axs:
        ax.set_xlim(float(a.omega_rad_s[0]), float(a.omega_rad_s[-1]))  # _new set a time axis
        ax.grid(True, which="both", alpha=0.3)
    _legend(axs[0])
    return fig


def draw(spec: ReportFigure, result: sim_core.Result) -> Figure:
    """The figure ``spec`` names, drawn from ``result`` (the run of ``spec.preset``)."""
    builders = {"output": output_figure, "control": control_figure, "disturbance": disturbance_figure,
                "frequency": frequency_figure}
    return builders[spec.kind](result, spec.title)


def save_figure(fig: Figure, path: Path) -> None:
    """The figure as a PNG with a palette of ``PNG_COLORS`` colours (a third of the bytes of full colour, no visible
    change for line plots) and no software tag, so that the same figure gives the same bytes."""
    full = io.BytesIO()
    fig.savefig(full, format="png", dpi=DPI)
    full.seek(0)
    with Image.open(full) as image:
        small = image.convert("RGB").quantize(colors=PNG_COLORS, method=Image.Quantize.FASTOCTREE,
                                              dither=Image.Dither.NONE)
    small.save(path, format="png", optimize=True)


# ---------------------------------------------------------------------------------------------- report


def _flat(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flat(value, path + "."))
        else:
            out[path] = value
    return out


def _description(scenario: sim_core.Scenario, path: str) -> str:
    """The pydantic description (with its unit) of a scenario field by dotted path, '' if it has none."""
    obj: Any = scenario
    desc = ""
    for part in path.split("."):
        if isinstance(obj, BaseModel):
            field = type(obj).model_fields.get(part)
            desc = (field.description or "") if field is not None else ""
            if part == "controller" and isinstance(obj, tuple(CONTROLLERS.values())):
                desc = "the lane's controller"
            obj = getattr(obj, part, None)
        elif isinstance(obj, Mapping):
            obj, desc = obj.get(part), ""
        else:
            return ""
    return desc


def _value(v: Any) -> str:
    if v is None:
        return "none"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return "none" if not v else f"`{json.dumps(v)}`"
    return f"`{v}`" if isinstance(v, str) else str(v)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _settings(results: Mapping[str, sim_core.Result]) -> list[str]:
    flats = {name: _flat(r.scenario.to_data()) for name, r in results.items()}
    first = next(iter(results.values())).scenario
    paths = list(dict.fromkeys(p for flat in flats.values() for p in flat if p.split(".")[0] not in SKIP_SETTINGS))
    common = [p for p in paths if len({json.dumps(flat.get(p)) for flat in flats.values()}) == 1]
    differ = [p for p in paths if p not in common]
    out = [f"All {len(results)} cases share these settings (dotted paths as `pm1r run --set` and the API spell "
           "them):", "", "| setting | value | what |", "|---|---|---|"]
    out += [f"| `{p}` | {_cell(_value(flats[first.name][p]))} | {_cell(_description(first, p))} |" for p in common]
    if differ:
        names = list(results)
        out += ["", "They differ in:", "", "| setting | " + " | ".join(names) + " | what |",
                "|---|" + "---|" * len(names) + "---|"]
        for p in differ:
            cells = " | ".join(_cell(_value(flats[n].get(p))) for n in names)
            out.append(f"| `{p}` | {cells} | {_cell(_description(results[names[0]].scenario, p))} |")
    extended = [n for n in results if paper.needs_extended(n)]
    if extended:
        what = ", ".join(f"`{k} = {v}`" for k, v in paper.EXTENDED_OVERRIDES.items())
        out += ["", f"The observer-order claim runs {' and '.join(extended)} once more with {what} (an ESO with "
                "more states; the paper's has three)."]
    return out


def _lane_of(result: sim_core.Result, controller: str) -> sim_core.LaneResult:
    return next(lane for lane in result.lanes.values() if lane.controller == controller)


def relative_to_paper(ours: float, reported: float) -> float:
    """(ours - paper) / paper: how far our value lies from the paper's, as a fraction of the paper's."""
    return (ours - reported) / reported if reported != 0.0 else math.inf


def _table(results: Mapping[str, sim_core.Result], names: Sequence[str]) -> list[str]:
    head = ["case", "index"] + [f"{LANE_TITLE[c]} {w}" for c in ("adrc", "mfc") for w in ("ours", "paper",
                                                                                         "vs paper")]
    out = ["| " + " | ".join(head) + " |", "|---|---|" + "---:|" * 6]
    for name in names:
        reported = paper.TABLE_II[paper.PAPER_CASE[name]]
        for key in INDICES:
            cells = [name, f"{INDEX_LABEL[key]} [{sim_core.UNITS[key]}]"]
            for ctrl in ("adrc", "mfc"):
                ours = _lane_of(results[name], ctrl).metrics[key]
                cells.append(f"{ours:.4g}")
                if key in reported[ctrl]:
                    rel = relative_to_paper(ours, reported[ctrl][key])
                    cells += [f"{reported[ctrl][key]:g}", f"{100 * rel:+.1f}%"]
                else:
                    cells += ["-", "-"]
            out.append("| " + " | ".join(cells) + " |")
    return out


def _claims(verdicts: Sequence[paper.Verdict]) -> list[str]:
    def count(vs: Sequence[paper.Verdict]) -> str:
        return f"{sum(v.holds for v in vs)} of {len(vs)}"

    per = [f"{count(mine)} in the {r} reading" for r in paper.READINGS
           if (mine := [v for v in verdicts if v.reading == r])]
    out = [f"{count(verdicts)} claim checks hold ({', '.join(per)}). Each of the paper's claims is checked on each "
           "reading by `sim_core.paper`, on our runs only."]
    for reading in paper.READINGS:
        mine = [v for v in verdicts if v.reading == reading]
        if not mine:
            continue
        out += ["", f"### {reading.capitalize()} reading: {paper.READING_TEXT[reading]}", ""]
        for v in mine:
            verdict = "holds" if v.holds else "does not hold"
            out.append(f"- {v.preset}: the paper's claim *{v.claim}* **{verdict}**: {v.detail}.")
    return out


def markdown(results: Mapping[str, sim_core.Result], verdicts: Sequence[paper.Verdict],
             figure_list: Sequence[ReportFigure], data_files: Sequence[tuple[str, str]] = ()) -> str:
    """``report.md``: settings, Table II beside the paper's, the claims, the figures (by relative path) and the
    data files written beside it (``(file name, what it holds)``)."""
    names = [n for n in paper.CASES if n in results]
    lines = [
        "# Reproducing the paper with pm1r", "",
        f"*{TITLE}*: its cases C1-C3 simulated by pm1r {sim_core.__version__} (`pm1r reproduce`), ADRC and MFC side "
        "by side in each, in two readings: the link angle as the controlled output (C1, C2, C3: the paper as "
        "printed) and the motor angle (C1-motor, C2-motor, C3-motor). The paper's numbers are shown beside ours as "
        "reported, never used as targets.", "",
        "## Scenario settings", "", *_settings({n: results[n] for n in names}), "",
        "## Table II: ours beside the paper's", "",
        "IAE of the tracking error e = q_ref - y and ISE of the control signal u over the horizon, as the paper "
        "computes them; *vs paper* is (ours - paper) / paper. IAE_true integrates |q_ref - q|, where the link (or "
        "motor) really is; the paper has no such index.",
    ]
    for reading, cases in paper.READINGS.items():
        mine = [n for n in cases if n in results]
        if mine:
            lines += ["", f"### {reading.capitalize()} reading: {paper.READING_TEXT[reading]}", "",
                      *_table(results, mine)]
    lines += ["", "## The paper's claims", "", *_claims(verdicts)]
    paper_figs = [f for f in figure_list if f.number is not None]
    if paper_figs:
        horizon = ", ".join(sorted({f"{results[n].scenario.duration:g} s" for n in names}))
        lines += ["", "## Figures 4-9", "",
                  "The paper's text keeps only the captions of its figures, so each is drawn here from our runs to "
                  "what its caption names: *output signals* are q_ref and each controller's measured output y "
                  "(the angle plus the output disturbance, which the controller brings to q_ref), *control "
                  f"signals* each controller's applied voltage u with the saturation limits; over the whole horizon "
                  f"({horizon}), ADRC and MFC overlaid in the dashboard's colours. Each figure comes in both readings "
                  "(link, then motor)."]
        for number in dict.fromkeys(f.number for f in paper_figs):
            group = [f for f in paper_figs if f.number == number]
            lines += ["", f"### {group[0].title}", ""]
            lines += [f"![{f.alt}]({f.file})" for f in group]
    extra = [f for f in figure_list if f.kind == "disturbance"]
    if extra:
        lines += ["", "## Disturbance estimates (not in the paper)", "",
                  "Each controller's estimate d̂ (ADRC: the ESO's extended state; MFC: F of eq. (24)) against the "
                  "true lumped disturbance d = q'' - b̂ u (b̂ = beta_hat or alpha_hat), and, where the output "
                  "disturbance moves, d_total = d plus its y'', which an estimator working on y actually chases. "
                  "Where a start-up spike (the sensor's jump in C2, which MFC's differences turn into a huge y'') "
                  "would flatten the rest, the view covers the 1st-99th percentile and says how far it goes.", ""]
        lines += [f"![{f.alt}]({f.file})" for f in extra]
    freq = [f for f in figure_list if f.kind == "frequency"]
    if freq:
        lines += ["", "## Frequency responses (not in the paper)", "",
                  "Each lane's loop linearised about the rest point and sampled as the controller runs it "
                  "(`pm1r analyze`; docs/analysis.md in the repository explains the plots): above, how much of "
                  "a sine disturbance of each frequency stays in the error e where the case's disturbance "
                  "enters (red line: C3's 12 rad/s); below, the loop gain at the plant input. Coulomb friction "
                  "and the saturation are left out, so a run that saturates is not described by these curves, "
                  "and the figure says so.", ""]
        lines += [f"![{f.alt}]({f.file})" for f in freq]
    if data_files:
        lines += ["", "## Data", ""]
        lines += [f"- [{file}]({file}): {what}" for file, what in data_files]
    return "\n".join(lines) + "\n"


def write_markdown(text: str, path: Path) -> None:
    path.write_text(text, encoding="utf-8")

"""What a recording of a run shows and how: its entities, their colours and styles, the default blueprint (the
viewer's layout) and the scenario and metrics as markdown.

A recording has application id ``pm1r`` and recording id = the run id. Two timelines index every sample n:
``time``, a duration of exactly n * round(T_s 1e9) nanoseconds (integer steps; float seconds would leave
999999/1000001 ns steps), and ``sample``, the sequence n.

Entities (``<lane>`` is the lane's name, units those of ``sim_core.SIGNALS``)::

    scenario                          static TextDocument: the scenario as markdown with its JSON
    metrics                           static TextDocument at the end: a table of every lane's metrics
    events                            TextLog: live changes (retunes) and notes, at their simulated time
    lanes/<lane>/output/{q_ref,q,y}                 rad      Scalars, every sample
    lanes/<lane>/control/{u,u_cmd}                  V        Scalars, every sample
    lanes/<lane>/control/{u_max,u_min}              V        the saturation limits +-u_max: two points per
                                                             logged chunk (absent when plant.u_max is null)
    lanes/<lane>/error/{e,e_true}                   rad      Scalars, every sample
    lanes/<lane>/disturbance/{d_hat,d_true,d_total} rad/s^2  Scalars, every sample
    lanes/<lane>/state/{dq_ref,ddq_ref,dq,qm,dqm,q_link,current,energy}   only with signals=tuple(GROUP_OF)
    lanes/<lane>/metrics              static AnyValues at the end: one field per metric (``sim_core.UNITS``)
    lanes/<lane>/arm/link             LineStrips2D: the link from its pivot to its tip, ARM_HZ of simulated time
    lanes/<lane>/arm/reference        LineStrips2D: the link where the reference would put it (a ghost)
    lanes/<lane>/arm/pivot            static Points2D

Each series is styled once with a static ``SeriesLines`` named ``"<lane> <signal>"``, in the lane's colour
(``lane_colors``: adrc blue, mfc orange, pd green, as on the dashboard): what the controller acts on or
estimates (q, u, e, d_hat) in the full colour and wide, references and truths (q_ref, u_cmd, e_true, d_total)
lighter, the measurement y and the true disturbance d_true darker and thin.

The arm: the link angle q_link = 0 hangs straight down from the pivot and positive angles swing it to the
right: in physical coordinates (x right, y up) the tip is at (L sin q_link, -L cos q_link). Rerun's 2D views
draw y pointing down (view coordinates are ignored in 2D, rerun-io/rerun#1387), so the strips are logged with
y negated, tip (L sin q_link, L cos q_link), and the arm hangs down on screen. Lane i's pivot sits at
(i * ARM_SPACING * L, 0) so the arms stand side by side. The ghost is at eta / out_gain * q_ref, the link
angle at which the controlled output equals its reference.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence

import rerun.blueprint as rrb

import sim_core

APP_ID = "pm1r"
ARM_HZ = 50.0  # arm frames per second of simulated time
ARM_SPACING = 2.5  # lane pivots apart, in link lengths
ARM_DRAW_L = 0.25  # [m] drawn link length when plant.L = 0

LANE_COLORS = {"adrc": "#1f77b4", "mfc": "#ff7f0e", "pd": "#883300"}  # as web/catalog.js; by lane, then controller
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#17becf")
LIMIT_COLOR = "#7f7f7f"

GROUPS: dict[str, tuple[str, ...]] = {
    "output": ("q_ref", "q", "y"),
    "control": ("u", "u_cmd"),
    "error": ("e", "e_true"),
    "disturbance": ("d_hat", "d_true", "d_total"),
    "state": ("dq_ref", "ddq_ref", "dq", "qm", "dqm", "q_link", "current", "energy"),
}
GROUP_OF = {sig: group for group, sigs in GROUPS.items() for sig in sigs}
DEFAULT_SIGNALS = tuple(s for s, group in GROUP_OF.items() if group != "state")  # what a recording holds

# (shade, width): shade > 0 lightens towards white, < 0 darkens towards black
SERIES_STYLE: dict[str, tuple[float, float]] = {
    "q_ref": (0.5, 1.5), "q": (0.0, 2.0), "y": (-0.35, 1.0),
    "u": (0.0, 2.0), "u_cmd": (0.5, 1.0),
    "e": (0.0, 2.0), "e_true": (0.5, 1.5),
    "d_hat": (0.0, 2.0), "d_true": (-0.35, 1.0), "d_total": (0.5, 1.0),
}

Rgba = tuple[int, int, int, int]


def entity(lane: str, signal: str) -> str:
    """The entity path of a lane's signal, e.g. ``lanes/adrc/output/q``."""
    return f"lanes/{lane}/{GROUP_OF[signal]}/{signal}"


def lane_colors(scenario: sim_core.Scenario) -> dict[str, str]:
    """A colour per lane: by lane name (adrc, mfc, pd), else by controller if free, else the next free one."""
    out: dict[str, str] = {}
    for name in scenario.lanes:
        if name in LANE_COLORS:
            out[name] = LANE_COLORS[name]
    for name, lane in scenario.lanes.items():
        if name in out:
            continue
        free = [c for c in PALETTE if c not in out.values()] or list(PALETTE)
        by_ctrl = LANE_COLORS.get(lane.controller)
        out[name] = by_ctrl if by_ctrl in free else free[0]
    return {name: out[name] for name in scenario.lanes}


def rgba(color: str, shade: float = 0.0, alpha: int = 255) -> Rgba:
    """``#rrggbb`` as RGBA bytes, lightened (shade > 0) or darkened (shade < 0) by |shade|."""
    rgb = [int(color[i : i + 2], 16) for i in (1, 3, 5)]
    target = 255 if shade > 0 else 0
    r, g, b = (round(c + (target - c) * abs(shade)) for c in rgb)
    return (r, g, b, alpha)


def packed(color: Rgba) -> int:
    """RGBA bytes as one ``0xRRGGBBAA`` integer, the form Rerun stores a colour in."""
    r, g, b, a = color
    return r << 24 | g << 16 | b << 8 | a


def time_ns_step(ts: float) -> int:
    """The ``time`` timeline's step per sample [ns]."""
    return round(ts * 1e9)


def default_blueprint(lanes: Sequence[str], arm_length: float = 1.0) -> rrb.Blueprint:
    """Four time-series views (output vs reference, voltage, disturbance estimate vs truth, error) with their
    time axes linked, the arm, and the scenario, metrics and events as text; the time panel on ``time``."""
    link = rrb.archetypes.TimeAxis(link=rrb.components.LinkAxis.LinkToGlobal)

    def series(name: str, group: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            origin="/", contents=[f"/lanes/{lane}/{group}/**" for lane in lanes], name=name, axis_x=link,
            plot_legend=rrb.PlotLegend(visible=True),
        )

    plots = rrb.Vertical(
        series("Output vs reference [rad]", "output"),
        series("Control voltage [V]", "control"),
        series("Disturbance estimate vs truth [rad/s^2]", "disturbance"),
        series("Tracking error [rad]", "error"),
    )
    # every arm in view whatever the time cursor: pivots ARM_SPACING link lengths apart, links hang or swing up
    reach = 1.25 * arm_length
    bounds = rrb.VisualBounds2D(x_range=[-reach, (len(lanes) - 1) * ARM_SPACING * arm_length + reach],
                                y_range=[-reach, reach])
    arm = rrb.Spatial2DView(origin="/", contents=[f"/lanes/{lane}/arm/**" for lane in lanes], name="Arm",
                            visual_bounds=bounds)
    text = rrb.Tabs(
        rrb.TextDocumentView(origin="/scenario", name="Scenario"),
        rrb.TextLogView(origin="/events", name="Events"),
        rrb.TextDocumentView(origin="/metrics", name="Metrics"),
    )
    return rrb.Blueprint(
        rrb.Horizontal(plots, rrb.Vertical(arm, text, row_shares=[3, 2]), column_shares=[3, 2]),
        rrb.TimePanel(timeline="time"),
        collapse_panels=False,
    )


def warm_up() -> None:
    """Pay now what the first recording would: pyarrow imports pandas on its first ``pa.array`` of a list (the
    blueprint's link axis makes one), about a second of CPU. For a worker process to call before it is ready."""
    default_blueprint(["warm-up"])


def scenario_markdown(scenario: sim_core.Scenario, title: str = "Scenario") -> str:
    data = json.dumps(scenario.to_data(), indent=2)
    return f"# {title}: `{scenario.name}`\n\n{scenario.description}\n\n```json\n{data}\n```\n"


def metrics_markdown(metrics: Mapping[str, Mapping[str, float]], message: str = "") -> str:
    names = [m for m in sim_core.UNITS if any(m in lane for lane in metrics.values())]
    lines = ["# Metrics", "", "| lane | " + " | ".join(f"{m} [{sim_core.UNITS[m]}]" for m in names) + " |",
             "|---|" + "---|" * len(names)]
    for lane, values in metrics.items():
        lines.append(f"| {lane} | " + " | ".join(f"{values[m]:.6g}" if m in values else "" for m in names) + " |")
    if message:
        lines += ["", message]
    return "\n".join(lines) + "\n"


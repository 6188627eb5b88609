"""The paper's reported results (Table II) and its qualitative claims, checked against this project's runs.

The paper simulates three cases, C1-C3, and reads them with the link angle as the output. This project runs
each case twice: as printed (presets ``C1``, ``C2``, ``C3``, the *link* reading) and with the motor angle as
the controlled output (``C1-motor`` .. ``C3-motor``, the *motor* reading). Each claim is a small function of
this project's :class:`~sim_core.results.Result` objects that says whether the claim holds for one reading
and why, with the numbers. The paper's Table II values are reported numbers to show beside ours, not
targets: nothing here compares against them.

Pure data and pure functions: no I/O, no simulation. The caller runs the presets (and, for the observer-order
claim, each case again with :data:`EXTENDED_OVERRIDES`) and passes the results in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .metrics import UNITS

if TYPE_CHECKING:
    from .results import LaneResult, Result

# ------------------------------------------------------------------------------------------------- data

#: Table II of the paper: IAE (of the tracking error) and ISE (of the control signal) by case and controller.
TABLE_II: Final[Mapping[str, Mapping[str, Mapping[str, float]]]] = {
    "C1": {"adrc": {"iae": 1.33, "ise": 133.8}, "mfc": {"iae": 1.32, "ise": 136.8}},
    "C2": {"adrc": {"iae": 49.76, "ise": 124.5}, "mfc": {"iae": 89.45, "ise": 168.6}},
    "C3": {"adrc": {"iae": 3.43, "ise": 145.8}, "mfc": {"iae": 1.43, "ise": 148.4}},
}

#: The presets of each reading, in the paper's order.
READINGS: Final[Mapping[str, tuple[str, ...]]] = {
    "link": ("C1", "C2", "C3"),
    "motor": ("C1-motor", "C2-motor", "C3-motor"),
}

#: What each reading takes as the controlled output.
READING_TEXT: Final[Mapping[str, str]] = {
    "link": "link angle as output (the paper as printed)",
    "motor": "motor angle as output",
}

#: Every preset the reproduction runs, link reading first.
CASES: Final[tuple[str, ...]] = READINGS["link"] + READINGS["motor"]

#: The paper's case (the key of :data:`TABLE_II`) of each preset.
PAPER_CASE: Final[Mapping[str, str]] = {name: name.split("-")[0] for name in CASES}

#: Overrides of the re-run for the observer-order claim: a 5-state ESO (D, D', D'') instead of the paper's 3.
EXTENDED_OVERRIDES: Final[Mapping[str, int]] = {"lanes.adrc.n_ext": 3}

#: Relative difference up to which two indices count as "similar" (C1), relative to the larger one.
SIMILAR_TOLERANCE: Final = 0.25

#: Settling band of the C2 claim, as a fraction of the reference's peak |q_ref| (0.05 rad for sin(t)).
SETTLE_FRACTION: Final = 0.05


class PaperFigure(NamedTuple):
    """One of the paper's result figures: its number, case, which signals it plots and its caption."""

    number: int
    case: str
    signals: str  # "output" (q_ref and each controller's output) or "control" (each controller's voltage)
    caption: str


#: Figures 4-9 of the paper as its text gives them (captions only: the plots themselves are not in the text).
FIGURES: Final[tuple[PaperFigure, ...]] = (
    PaperFigure(4, "C1", "output", "C1: output signals in the case of no external disturbance."),
    PaperFigure(5, "C1", "control", "C1: control signals in the case of no external disturbance."),
    PaperFigure(6, "C2", "output", "C2: output signals in the case of external disturbance d = 10."),
    PaperFigure(7, "C2", "control", "C2: control signals in the case of external disturbance d = 10."),
    PaperFigure(8, "C3", "output", "C3: output signals in the case of ext. dist. d = 0.05 sin(12t)."),
    PaperFigure(9, "C3", "control", "C3: control signals in the case of ext. dist. d = 0.05 sin(12t)."),
)


def table_ii_data() -> dict[str, dict[str, dict[str, float]]]:
    """A plain, mutable copy of :data:`TABLE_II` (for JSON output)."""
    return {case: {ctrl: dict(vals) for ctrl, vals in lanes.items()} for case, lanes in TABLE_II.items()}


def reading_of(preset: str) -> str:
    """``'link'`` or ``'motor'``: the reading a preset of :data:`CASES` belongs to."""
    for reading, names in READINGS.items():
        if preset in names:
            return reading
    raise ValueError(f"preset {preset!r} is not one of the paper's cases {', '.join(CASES)}")


# ---------------------------------------------------------------------------------------------- checks


class Check(NamedTuple):
    """The outcome of one claim on one result: ``holds`` and a ``detail`` line with the numbers."""

    holds: bool
    detail: str


def _lane(result: Result, controller: str) -> LaneResult:
    for lane in result.lanes.values():
        if lane.controller == controller:
            return lane
    raise ValueError(f"the result of {result.scenario.name!r} has no {controller} lane")


def _diverged(*lanes: LaneResult) -> Check | None:
    bad = [f"{lane.name} diverged at t = {lane.diverged_at:g} s" for lane in lanes if lane.diverged_at is not None]
    if not bad:
        return None
    return Check(False, "; ".join(bad) + ": the comparison needs complete runs")


def _g(x: float) -> str:
    return f"{x:.4g}"


def relative_difference(a: float, b: float) -> float:
    """|a - b| relative to the larger magnitude: 0 for a == b, 1 when one of them is 0 (0 if both are)."""
    big = max(abs(a), abs(b))
    return 0.0 if big == 0.0 else abs(a - b) / big


def settling_time(t: NDArray[np.float64], e: NDArray[np.float64], tol: float) -> float:
    """The first sample time after which |e| stays below ``tol`` up to the end of the signal.

    Parameters
    ----------
    t, e : arrays of equal length
        Sample times [s] and the error [rad].
    tol : float
        Width of the band [rad].

    Returns
    -------
    float
        ``t[k]`` for the smallest k with |e[j]| < tol for all j >= k; ``inf`` if the last sample is outside the
        band (the error never settles within the horizon). Non-finite samples count as outside.
    """
    outside = np.flatnonzero(~(np.abs(e) < tol))
    if outside.size == 0:
        return float(t[0]) if t.size else 0.0
    k = int(outside[-1]) + 1
    return float(t[k]) if k < t.size else math.inf


def _settling(lane: LaneResult, fraction: float) -> tuple[float, float]:
    if lane.signals is None:
        raise ValueError("the settling-time claim needs a result with signals (simulate, not keep_signals=False)")
    sig = lane.signals
    peak = float(np.max(np.abs(sig["q_ref"]), initial=0.0))
    tol = fraction * (peak if peak > 0.0 else 1.0)
    return settling_time(sig["t"], sig["e"], tol), tol


def similar_quality(result: Result, tolerance: float = SIMILAR_TOLERANCE) -> Check:
    """C1: "ADRC and MFC give similar tracking quality and control energy".

    Holds when IAE and ISE of the two lanes each differ by at most ``tolerance`` relative to the larger.
    """
    a, m = _lane(result, "adrc"), _lane(result, "mfc")
    if (bad := _diverged(a, m)) is not None:
        return bad
    parts, ok = [], True
    for key in ("iae", "ise"):
        x, y = a.metrics[key], m.metrics[key]
        rel = relative_difference(x, y)
        ok = ok and rel <= tolerance
        parts.append(f"{key.upper()} ADRC {_g(x)} vs MFC {_g(y)} {UNITS[key]} ({rel:.1%} apart)")
    return Check(ok, "; ".join(parts) + f"; similar means within {tolerance:.0%}")


def _compare(result: Result, key: str, mfc_larger: bool) -> Check:
    a, m = _lane(result, "adrc"), _lane(result, "mfc")
    if (bad := _diverged(a, m)) is not None:
        return bad
    x, y = a.metrics[key], m.metrics[key]
    holds = y > x if mfc_larger else y < x
    return Check(holds, f"{key.upper()} MFC {_g(y)} vs ADRC {_g(x)} {UNITS[key]}")


def mfc_iae_above_adrc(result: Result) -> Check:
    """C2: "IAE(MFC) > IAE(ADRC)"."""
    return _compare(result, "iae", mfc_larger=True)


def mfc_iae_below_adrc(result: Result) -> Check:
    """C3: "IAE(MFC) < IAE(ADRC)"."""
    return _compare(result, "iae", mfc_larger=False)


def mfc_ise_above_adrc(result: Result) -> Check:
    """C3: "ISE(MFC) > ISE(ADRC)": MFC pays for its tracking with more control energy."""
    return _compare(result, "ise", mfc_larger=True)


def adrc_settles_first(result: Result, fraction: float = SETTLE_FRACTION) -> Check:
    """C2: "MFC shows temporary oscillations in the first seconds; ADRC adapts faster".

    Compares the settling times (:func:`settling_time`) of the measured error e = q_ref - y into the band
    ``fraction`` x peak |q_ref| (0.05 rad for sin(t)); holds when ADRC's is earlier than MFC's. A lane that
    never settles within the horizon has settling time infinity, so the claim fails if neither settles.
    """
    a, m = _lane(result, "adrc"), _lane(result, "mfc")
    if (bad := _diverged(a, m)) is not None:
        return bad
    (ta, tol), (tm, _) = _settling(a, fraction), _settling(m, fraction)

    def shown(x: float) -> str:
        return f"from t = {x:.3f} s" if math.isfinite(x) else f"never within {result.scenario.duration:g} s"

    detail = f"|e| = |q_ref - y| stays below {tol:g} rad: ADRC {shown(ta)}, MFC {shown(tm)}"
    return Check(ta < tm, detail)


def more_states_help(result: Result, extended: Result) -> Check:
    """C3: "a 3-state ESO fully rejects only constant disturbances; more observer states improve ADRC".

    ``result`` is the case as run (ADRC with the paper's n_ext = 1, a 3-state ESO) and ``extended`` the same
    case with :data:`EXTENDED_OVERRIDES` (n_ext = 3, a 5-state ESO); holds when the extended ADRC's IAE is lower.
    """
    a, x = _lane(result, "adrc"), _lane(extended, "adrc")
    if (bad := _diverged(a, x)) is not None:
        return bad
    i1, i3 = a.metrics["iae"], x.metrics["iae"]
    return Check(i3 < i1, f"IAE ADRC n_ext=3 {_g(i3)} vs n_ext=1 {_g(i1)} {UNITS['iae']}")


# ------------------------------------------------------------------------------------------- the claims


@dataclass(frozen=True)
class Claim:
    """One qualitative claim of the paper: its case, its wording and the function that checks it."""

    case: str
    text: str
    check: Callable[[Result, Result | None], Check]
    extended: bool = False  # needs the re-run with EXTENDED_OVERRIDES


def _plain(fn: Callable[[Result], Check]) -> Callable[[Result, Result | None], Check]:
    return lambda result, _extended: fn(result)


def _with_extended(result: Result, extended: Result | None) -> Check:
    if extended is None:
        raise ValueError("this claim needs the case run again with EXTENDED_OVERRIDES")
    return more_states_help(result, extended)


CLAIMS: Final[tuple[Claim, ...]] = (
    Claim("C1", "ADRC and MFC give similar tracking quality and control energy", _plain(similar_quality)),
    Claim("C2", "IAE(MFC) > IAE(ADRC)", _plain(mfc_iae_above_adrc)),
    Claim("C2", "MFC shows temporary oscillations in the first seconds; ADRC adapts faster",
          _plain(adrc_settles_first)),
    Claim("C3", "IAE(MFC) < IAE(ADRC)", _plain(mfc_iae_below_adrc)),
    Claim("C3", "ISE(MFC) > ISE(ADRC): MFC pays with more control energy", _plain(mfc_ise_above_adrc)),
    Claim("C3", "a 3-state ESO fully rejects only constant disturbances; more observer states improve ADRC",
          _with_extended, extended=True),
)


@dataclass(frozen=True)
class Verdict:
    """A claim checked on one preset: paper case, reading, preset, claim text, holds, detail."""

    case: str
    reading: str
    preset: str
    claim: str
    holds: bool
    detail: str

    def to_data(self) -> dict[str, str | bool]:
        return {"case": self.case, "reading": self.reading, "preset": self.preset, "claim": self.claim,
                "holds": self.holds, "detail": self.detail}


def needs_extended(preset: str) -> bool:
    """Whether a preset's claims need the re-run with :data:`EXTENDED_OVERRIDES`."""
    return any(c.extended and c.case == PAPER_CASE[preset] for c in CLAIMS)


def evaluate(preset: str, result: Result, extended: Result | None = None) -> list[Verdict]:
    """Every claim of the preset's paper case, checked on its result (and the extended re-run, if needed)."""
    case, reading = PAPER_CASE[preset], reading_of(preset)
    out = []
    for claim in CLAIMS:
        if claim.case == case:
            holds, detail = claim.check(result, extended)
            out.append(Verdict(case, reading, preset, claim.text, holds, detail))
    return out


def evaluate_all(results: Mapping[str, Result], extended: Mapping[str, Result]) -> list[Verdict]:
    """:func:`evaluate` for every preset of :data:`CASES` in ``results``, in that order."""
    return [v for name in CASES if name in results for v in evaluate(name, results[name], extended.get(name))]

"""Identification of a record (``sim_core.identify``) as the API and the CLI read it: named columns of CSV text (or
of a Parquet table, the CLI's), the lane of a file with several, and the answer as JSON.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

import sim_core
from server.models.lab import IdentificationOut, IdentificationRequest
from sim_core.identify import DataError, Estimate, Identification, identify

from .presets import requested

Array = NDArray[np.float64]
# each column's accepted names, the first found used: y (the measurement) before q (pm1r's true angle)
COLUMNS = {"t": ("t", "time"), "u": ("u", "v", "voltage"), "y": ("y", "q")}
UNITS = {"t": "s", "u": "V", "y": "rad"}
MAX_SAMPLES = 200_000  # an identification's samples at most (and the server's max_samples): its time is theirs
SUPERSEDED = ("superseded by a newer identification of yours: a student has one computed at a time, and of those "
              "sent meanwhile only the newest waits for it")


def csv_columns(text: str, where: str) -> dict[str, NDArray[Any]]:
    """The columns of CSV text with a header row, by name, as text; DataError names what is wrong."""
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise DataError(f"{where}: empty; a header row of column names is needed")
    header, body = [h.strip() for h in rows[0]], rows[1:]
    for i, row in enumerate(body):
        if len(row) != len(header):
            raise DataError(f"{where} line {i + 2}: {len(row)} fields, the header has {len(header)}")
    return {name: np.array([r[j] for r in body], dtype=object) for j, name in enumerate(header)}


def _is_number(v: Any) -> bool:
    try:
        float(v)
    except (TypeError, ValueError):
        return False
    return True


def _column(cols: Mapping[str, NDArray[Any]], key: str, rows: NDArray[Any] | slice) -> Array:
    names = COLUMNS[key]
    name = next((n for n in names if n in cols), None)
    if name is None:
        raise DataError(f"{key}: no column named {' or '.join(names)} ({UNITS[key]}); the file has "
                        f"{', '.join(cols) or 'none'}")
    raw = cols[name][rows]
    try:
        return np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError):
        bad = next(i for i, v in enumerate(raw.tolist()) if not _is_number(v))
        raise DataError(f"{name}[{bad}] = {raw[bad]!r}: not a number") from None


def record(cols: Mapping[str, NDArray[Any]], lane: str | None, where: str,
           max_samples: int = MAX_SAMPLES) -> tuple[Array, Array, Array, str | None]:
    """t, u, y of the columns (of ``lane``'s rows with a lane column), and the lane read."""
    rows: NDArray[Any] | slice = slice(None)
    if "lane" in cols:
        names = list(dict.fromkeys(str(v) for v in cols["lane"].tolist()))
        if lane is None:
            if len(names) > 1:
                raise DataError(f"lane: {where} holds lanes {', '.join(names)}; pick one")
            lane = names[0] if names else None
        elif lane not in names:
            raise DataError(f"lane = {lane!r}: not in {where}; its lanes: {', '.join(names)}")
        rows = np.flatnonzero(cols["lane"].astype(str) == lane)
    elif lane is not None:
        raise DataError(f"lane = {lane!r}: {where} has no lane column")
    t = _column(cols, "t", rows)
    if t.shape[0] > max_samples:
        raise DataError(f"t: {t.shape[0]} samples; at most {max_samples} in one identification")
    return t, _column(cols, "u", rows), _column(cols, "y", rows), lane


def _num(x: float) -> float | None:
    return x if np.isfinite(x) else None


def _estimate(e: Estimate) -> dict[str, Any]:
    return {"value": _num(e.value), "ci95": [_num(e.ci95[0]), _num(e.ci95[1])], "unit": e.unit, "held": e.held}


def to_data(ident: Identification, lane: str | None) -> dict[str, Any]:
    """The identification as JSON: parameters and groups with their intervals, the fit, the suggested gains and
    the overrides that apply the fitted plant (non-finite numbers as null)."""
    fit = {k: (_num(v) if isinstance(v, float) else v) for k, v in vars(ident.fit).items()}
    return {
        "parameters": {k: _estimate(e) for k, e in ident.parameters.items()},
        "groups": {k: _estimate(e) for k, e in ident.groups.items()},
        "fixed": dict(ident.fixed),
        "fit": {**fit, "lane": lane},
        "suggested": {k: _num(v) for k, v in ident.suggested.items()},
        "overrides": {k: _num(v) for k, v in ident.overrides().items()},
    }


def identify_upload(req: IdentificationRequest, limits: sim_core.Limits) -> IdentificationOut:
    """The request's record identified with its scenario's structure (CPU-bound: the route calls it off the event
    loop; its time is bounded by the samples, at most ``MAX_SAMPLES`` and the server's max_samples)."""
    sc = requested(req.preset, req.scenario, req.overrides, limits)
    t, u, y, lane = record(csv_columns(req.csv, "csv"), req.lane, "csv", min(MAX_SAMPLES, limits.max_samples))
    ident = identify(t, u, y, sc, req.fix, holdout=req.holdout, segment_s=req.segment_s)
    return IdentificationOut.model_validate(to_data(ident, lane))

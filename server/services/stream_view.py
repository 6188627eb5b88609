"""What a chart of ``px`` pixel columns over a window of ``window`` seconds can show of a run's signals: per
column of samples, the smallest and the largest value, in the order they occurred (so that where a signal rises or
falls through a column they are its first and last samples, and the line drawn through them runs on as the full
data's does). A stream asked for ``px`` and ``window`` sends these columns instead of every sample.

The column is a whole number of samples from a short ladder (every whole number to 32, then about 2^(1/8)
apart), the largest that is no wider than ``window / px``: whatever ``px`` and ``window`` a caller
asks for, a run's streams are reduced in at most ``len(LADDER)`` ways, and clients whose charts differ a little
share one encoding. A column finer than a pixel costs a few more bytes and shows the same. Where a column would be
two samples or fewer the reduction saves nothing: the stream sends the exact samples, as without ``px``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from server.services.signal_buffer import Array

PX = (100, 4096)  # pixel columns of a chart: the allowed range of ``px``
WINDOW_S = (0.1, 86_400.0)  # seconds a chart shows: the allowed range of ``window``
LADDER: tuple[int, ...] = tuple(sorted({*range(1, 33), *(round(2 ** (i / 8)) for i in range(40, 161))}))  # to 2^20
EXACT_BELOW = 3  # columns of fewer samples than this: the exact samples are no more bytes
STATE_EVERY = 6  # frames: a reduced stream sends metrics and lane status with every 6th (5 a second at 30)


class ViewError(ValueError):
    """``px`` or ``window`` out of its range, or asked with an option it cannot go with."""


@dataclass(frozen=True)
class View:
    """Columns of ``samples`` samples each: column j holds samples j * samples .. (j + 1) * samples - 1."""

    samples: int


def check(px: int | None, window: float | None) -> tuple[int, float] | None:
    """The chart's ``px`` and ``window`` from a query, both or neither; ViewError naming the value and range."""
    if px is None and window is None:
        return None
    if px is None or window is None:
        given, missing = ("px", "window") if px is not None else ("window", "px")
        raise ViewError(f"{given} needs {missing}: a chart's pixel columns (px) and the seconds it shows (window)")
    if not PX[0] <= px <= PX[1]:
        raise ViewError(f"px = {px}: allowed {PX[0]} to {PX[1]} (the chart's width in pixel columns)")
    if not (math.isfinite(window) and WINDOW_S[0] <= window <= WINDOW_S[1]):
        raise ViewError(f"window = {window}: allowed {WINDOW_S[0]} to {WINDOW_S[1]:g} s (the time span the chart "
                        "shows)")
    return px, window


def view_for(px: int, window: float, ts: float) -> View | None:
    """The columns of a chart ``px`` wide showing ``window`` seconds of samples ``ts`` apart; None for exact."""
    wide = window / px / ts
    samples = max((c for c in LADDER if c <= wide * (1 + 1e-9)), default=1)
    return View(samples) if samples >= EXACT_BELOW else None


def columns(values: Array, a: int, samples: int) -> tuple[int, Array]:
    """The columns of ``values`` (rows, m), samples a .. a + m - 1: the first column's index and, per row, each
    column's two extremes in the order they occurred, interleaved: shape (rows, 2 * columns). A column the values
    cover only in part is reduced over the part (nan where it has no value that is not nan)."""
    rows, m = values.shape
    j0 = a // samples
    j1 = -(-(a + m) // samples)
    padded = np.full((rows, (j1 - j0) * samples), np.nan)
    start = a - j0 * samples
    padded[:, start:start + m] = values
    cols = padded.reshape(rows, j1 - j0, samples)
    missing = np.isnan(cols)
    lo_at = np.where(missing, np.inf, cols).argmin(axis=2)
    hi_at = np.where(missing, -np.inf, cols).argmax(axis=2)
    lo = np.take_along_axis(cols, lo_at[..., None], axis=2)[..., 0]
    hi = np.take_along_axis(cols, hi_at[..., None], axis=2)[..., 0]
    first = np.where(lo_at <= hi_at, lo, hi)
    second = np.where(lo_at <= hi_at, hi, lo)
    return j0, np.stack([first, second], axis=2).reshape(rows, 2 * (j1 - j0))

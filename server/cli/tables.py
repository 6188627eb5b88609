"""Plain text tables and JSON-safe numbers for what the commands print."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any


def num(x: float) -> float | None:
    """A JSON-safe float: None for nan/inf."""
    return x if math.isfinite(x) else None


def table(header: Sequence[str], rows: Sequence[Sequence[str]], left: int = 1) -> str:
    """A plain text table: the first ``left`` columns left-aligned, the others right-aligned."""
    widths = [max(len(r[i]) for r in (header, *rows)) for i in range(len(header))]
    lines = []
    for row in (header, *rows):
        cells = [c.ljust(w) if i < left else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True))]
        lines.append("  ".join(cells).rstrip())
    return "\n".join(lines)


def value(v: Any) -> str:
    """A setting's value as printed: floats to four figures, others as they are."""
    return f"{v:.4g}" if isinstance(v, float) else str(v)

"""A pm1r recording read back as columns: each lane's signals by sample, for the commands that take a run's data
from its recording (``pm1r identify FILE.rrd``)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from server.recording.blueprint import GROUP_OF

_VALUES = "Scalars:scalars"


class NotARecording(ValueError):
    """The file is not a Rerun recording of a pm1r run (the message says why)."""


def read_signals(path: Path, signals: tuple[str, ...]) -> dict[str, NDArray[Any]]:
    """The ``signals`` of every lane of the recording at ``path`` as long columns: ``t`` [s], ``lane`` and one
    column per signal, a row per lane and sample, in sample order (as ``pm1r run --csv`` writes them)."""
    from rerun.chunk import RrdReader  # (rerun's reader loads in a second: only for a recording)

    try:
        with warnings.catch_warnings():  # a recording of a run stopped by a kill ends without a footer
            warnings.filterwarnings("ignore", message="RRD file has no footer")
            reader = RrdReader(path)
            parts: dict[tuple[str, str], list[tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]]] = {}
            for chunk in reader.stream():
                lane, signal = _lane_signal(chunk.entity_path, signals)
                if lane is None or chunk.is_static:
                    continue
                rb = chunk.to_record_batch()
                sample = rb.column("sample").to_numpy().astype(np.int64)
                time = rb.column("time").cast("int64").to_numpy()
                values = np.asarray([v[0] if v else np.nan for v in rb.column(_VALUES).to_pylist()], np.float64)
                parts.setdefault((lane, signal), []).append((sample, time, values))
    except (OSError, ValueError, RuntimeError) as exc:
        raise NotARecording(f"{path}: not a Rerun recording pm1r can read ({exc})") from None
    lanes = list(dict.fromkeys(lane for lane, _ in parts))  # (in the order the recording has them)
    if not lanes:
        raise NotARecording(f"{path}: a Rerun recording without the lanes' {', '.join(signals)} (not a pm1r run's)")
    out: dict[str, list[NDArray[Any]]] = {"t": [], "lane": [], **{s: [] for s in signals}}
    for lane in lanes:
        base = parts.get((lane, signals[0]))
        if base is None:
            raise NotARecording(f"{path}: lane {lane} has no {signals[0]}")
        k, t = _joined(base)
        out["t"].append(t.astype(np.float64) * 1e-9)
        out["lane"].append(np.full(k.shape[0], lane, dtype=object))
        for s in signals:
            got = parts.get((lane, s))
            if got is None:
                raise NotARecording(f"{path}: lane {lane} has no {s}")
            ks, _, v = (np.concatenate(x) for x in zip(*got, strict=True))
            order = np.argsort(ks, kind="stable")
            ks, v = ks[order], v[order]
            if not np.array_equal(ks, k):
                raise NotARecording(f"{path}: lane {lane}'s {s} and {signals[0]} are not of the same samples")
            out[s].append(v)
    return {name: np.concatenate(cols) for name, cols in out.items()}


def _joined(parts: list[tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]]
            ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    k = np.concatenate([p[0] for p in parts])
    t = np.concatenate([p[1] for p in parts])
    order = np.argsort(k, kind="stable")
    return k[order], t[order]


def _lane_signal(path: str, signals: tuple[str, ...]) -> tuple[str | None, str]:
    """(lane, signal) of an entity path ``/lanes/<lane>/<group>/<signal>`` of one of ``signals``, else None."""
    bits = path.strip("/").split("/")
    if len(bits) == 4 and bits[0] == "lanes" and bits[3] in signals and GROUP_OF.get(bits[3]) == bits[2]:
        return bits[1], bits[3]
    return None, ""


__all__ = ["NotARecording", "read_signals"]

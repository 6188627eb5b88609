"""Signals that make a record identify well: a logarithmic chirp, a PRBS and a multisine.

The groups (``groups``) are told apart by what moves them: the gain by the voltage, the viscous and Coulomb
terms by the velocity and its sign, gravity by the angle. A signal that sweeps its band (chirp), switches at
random (PRBS) or sums sines over it (multisine) moves them all, and reverses the velocity often enough for the
Coulomb term to show.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import chirp as _chirp
from scipy.signal import max_len_seq

from ..exceptions import ScenarioError

Array = NDArray[np.float64]
SIGNALS = ("chirp", "prbs", "multisine")
MULTISINE_TERMS = 9  # a pm1r reference sums at most 9 sines (one and 8 extra)


@dataclass(frozen=True)
class Excitation:
    """A sampled excitation: ``value`` [V, or rad for a reference] at times ``t`` [s]; for a multisine its
    sines (amplitude, frequency [rad/s], phase [rad]) too."""

    kind: str
    t: Array
    value: Array
    sines: tuple[tuple[float, float, float], ...] = ()


def _check(duration: float, ts: float, amplitude: float, f0: float, f1: float) -> int:
    if not 0 < ts <= duration:
        raise ScenarioError(f"ts = {ts} s, duration = {duration} s: allowed 0 < ts <= duration")
    n = math.ceil(duration / ts - 1e-9)
    if n > 10_000_000:
        raise ScenarioError(f"duration / ts = {n} samples: at most 10000000")
    if not amplitude > 0:
        raise ScenarioError(f"amplitude = {amplitude}: allowed > 0")
    if not 0 < f0 < f1 <= 0.5 / ts:
        raise ScenarioError(f"band = {f0}:{f1} Hz: allowed 0 < f0 < f1 <= 1/(2 ts) = {0.5 / ts:g} Hz")
    return n


def excitation(kind: str, duration: float, ts: float, amplitude: float, f0: float, f1: float,
               seed: int = 0) -> Excitation:
    """``kind`` (chirp, prbs, multisine) over ``duration`` [s] at ``ts`` [s], peak ``amplitude``, band f0 .. f1
    [Hz].

    chirp: amplitude sin of a frequency rising logarithmically from f0 to f1 over the duration. prbs: a
    maximum-length sequence of +-amplitude, each level held 1/(2 f1) s (its spectrum is flat up to about
    f1/2 and its slowest content reaches f0 if the sequence is long enough). multisine: ``MULTISINE_TERMS``
    sines log-spaced over the band, each of amplitude proportional to 1/frequency (equal velocity), with
    Schroeder's phases (a low crest factor), scaled to the peak.
    """
    n = _check(duration, ts, amplitude, f0, f1)
    t: Array = np.arange(n, dtype=np.float64) * ts
    if kind == "chirp":
        wave: Array = amplitude * _chirp(t, f0, max(duration, ts), f1, method="logarithmic", phi=-90)
        return Excitation(kind, t, wave)
    if kind == "prbs":
        hold = max(1, int(round(0.5 / (f1 * ts))))
        nbits = max(4, math.ceil(math.log2(n / hold + 1)))
        seq = max_len_seq(nbits, state=np.random.default_rng(seed).integers(0, 2, nbits) | (np.arange(nbits) == 0),
                          length=math.ceil(n / hold))[0]
        levels: Array = amplitude * (2.0 * np.repeat(seq.astype(np.float64), hold)[:n] - 1.0)
        return Excitation(kind, t, levels)
    if kind == "multisine":
        freqs = np.geomspace(f0, f1, MULTISINE_TERMS) * 2 * math.pi
        k = np.arange(1, MULTISINE_TERMS + 1)
        phases = -math.pi * k * (k - 1) / MULTISINE_TERMS  # Schroeder
        weights = freqs[0] / freqs
        value = (weights[:, None] * np.sin(freqs[:, None] * t + phases[:, None])).sum(axis=0)
        scale = amplitude / float(np.max(np.abs(value)))
        sines = tuple((float(scale * w), float(f), float(math.remainder(p, 2 * math.pi)))
                      for w, f, p in zip(weights, freqs, phases, strict=True))
        scaled: Array = scale * value
        return Excitation(kind, t, scaled, sines)
    raise ScenarioError(f"signal = {kind!r}: unknown; allowed: {', '.join(SIGNALS)}")


def peak_acceleration(sines: tuple[tuple[float, float, float], ...], t: Array) -> float:
    """max |q_ref''| [rad/s^2] of a sum of sines (amplitude, frequency, phase) at times ``t``."""
    acc = sum((-a * w * w * np.sin(w * t + p) for a, w, p in sines), np.zeros_like(t))
    return float(np.max(np.abs(acc)))

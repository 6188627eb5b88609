"""Monte Carlo spreads of a sweep: random draws of numeric fields around the base scenario's values.

Forms (``parse_monte_carlo``): ``field=rel:s`` uniform in base (1 +- s), ``field=abs:s`` uniform in base +- s,
``field=normal:rel:s`` and ``field=normal:abs:s`` normal with standard deviation s (relative or absolute).
Each field's draws come from their own stream seeded by the sweep's seed and the field's path, so the same
seed gives the same numbers whatever other fields are drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .exceptions import ScenarioError

Array = NDArray[np.float64]

MC_FORMS = ("rel:s (uniform, base (1 +- s)), abs:s (uniform, base +- s), normal:rel:s or normal:abs:s "
            "(normal, standard deviation s relative or absolute), s >= 0")

MC_SAMPLES = 100  # Monte Carlo draws per grid point when none are given


def samples_for(samples: int | None, n_monte_carlo: int) -> int:
    """Draws per grid point: as given, else ``MC_SAMPLES`` with Monte Carlo fields and one without."""
    return samples if samples is not None else (MC_SAMPLES if n_monte_carlo else 1)


@dataclass(frozen=True)
class MonteCarloField:
    """A random spread of one numeric field: ``uniform`` on [-1, 1] or standard ``normal`` draws z, scaled
    by ``spread`` and applied relative (base (1 + s z)) or absolute (base + s z)."""

    path: str
    distribution: Literal["uniform", "normal"]
    mode: Literal["rel", "abs"]
    spread: float

    def unit_draws(self, samples: int, seed: int) -> Array:
        """The ``samples`` unit draws z of this field for ``seed``: its own stream, seeded by seed and path."""
        rng = np.random.default_rng(np.random.SeedSequence([seed, *self.path.encode()]))
        if self.distribution == "uniform":
            return rng.uniform(-1.0, 1.0, samples)
        return rng.standard_normal(samples)

    def values(self, base: float, samples: int, seed: int) -> Array:
        """The field's value in each of the ``samples`` runs of a grid point, around ``base``."""
        z = self.unit_draws(samples, seed)
        out: Array = base * (1.0 + self.spread * z) if self.mode == "rel" else base + self.spread * z
        return out


def _parse_mc_item(text: str) -> MonteCarloField:
    path, sep, spec = text.partition("=")
    path = path.strip()
    if not sep or not path:
        raise ScenarioError(f"Monte Carlo {text!r}: expected FIELD=SPREAD, e.g. plant.J=rel:0.3; "
                            f"SPREAD: {MC_FORMS}")
    parts = [p.strip() for p in spec.split(":")]
    dist = "uniform"
    if len(parts) == 3 and parts[0] in ("normal", "uniform"):
        dist = parts[0]
        parts = parts[1:]
    if len(parts) != 2 or parts[0] not in ("rel", "abs"):
        raise ScenarioError(f"Monte Carlo {path} = {spec.strip()!r}: not a spread; allowed: {MC_FORMS}")
    try:
        s = float(parts[1])
    except ValueError:
        raise ScenarioError(
            f"Monte Carlo {path} = {spec.strip()!r}: s = {parts[1]!r} is not a number; allowed: {MC_FORMS}"
        ) from None
    if not (math.isfinite(s) and s >= 0):
        raise ScenarioError(f"Monte Carlo {path} = {spec.strip()!r}: s must be finite and >= 0; allowed: {MC_FORMS}")
    return MonteCarloField(path, "normal" if dist == "normal" else "uniform",
                           "rel" if parts[0] == "rel" else "abs", s)


def parse_monte_carlo(text: str) -> tuple[MonteCarloField, ...]:
    """Monte Carlo spreads from ``FIELD=SPREAD,...``, as ``pm1r sweep --monte-carlo`` takes them.

    Parameters
    ----------
    text : str
        e.g. ``"plant.J=rel:0.3,plant.f_c=normal:abs:0.001"``; forms in ``MC_FORMS``.

    Returns
    -------
    tuple of MonteCarloField
        One per comma-separated item, in order.
    """
    items = [item for item in (t.strip() for t in text.split(",")) if item]
    if not items:
        raise ScenarioError(f"Monte Carlo {text!r}: no fields; expected FIELD=SPREAD,...; SPREAD: {MC_FORMS}")
    return tuple(_parse_mc_item(item) for item in items)


__all__ = ["MC_FORMS", "MC_SAMPLES", "MonteCarloField", "parse_monte_carlo", "samples_for"]

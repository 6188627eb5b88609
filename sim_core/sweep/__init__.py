"""Parameter sweeps and Monte Carlo robustness studies: many scenarios from one, run through the batch path.

A ``Sweep`` is a base scenario, grid axes (``axes.Axis``) over any field given by its dotted path
(``lanes.adrc.omega``, ``plant.J``, ``ts``, ...) and Monte Carlo spreads (``monte_carlo.MonteCarloField``) of
numeric fields with a seed. Run ``i`` is the base with the overrides ``Sweep.overrides(i)`` applied by the one
override mechanism (``with_overrides``), so a sweep run is exactly the scenario ``pm1r run --set ...`` would
simulate. ``run_sweep`` simulates them in chunks through ``simulate_many`` and returns a ``SweepResult``: one row
per run with the values used and every metric per lane. Every grid point gets the same ``samples`` draws
(common random numbers), so configurations are compared on the same perturbed plants.

The package, one noun a module: ``definition`` (``Sweep``), ``result`` (``SweepResult``, ``Pick``) and ``running``
(chunks through the batch path and their assembly); the axes and the spreads are ``sim_core.axes`` and
``sim_core.monte_carlo``.
"""

from ..axes import AXIS_FORMS, Axis, axis_size, parse_axis, parse_axis_values, split_axis
from ..monte_carlo import MC_FORMS, MonteCarloField, parse_monte_carlo, samples_for
from .definition import Sweep, count_runs
from .result import STATUSES, Pick, SweepResult
from .running import SweepPart, assemble, chunk_bounds, run_chunk, run_sweep

__all__ = ["AXIS_FORMS", "MC_FORMS", "STATUSES", "Axis", "MonteCarloField", "Pick", "Sweep", "SweepPart",
           "SweepResult", "assemble", "axis_size", "chunk_bounds", "count_runs", "parse_axis", "parse_axis_values",
           "parse_monte_carlo", "run_chunk", "run_sweep", "samples_for", "split_axis"]

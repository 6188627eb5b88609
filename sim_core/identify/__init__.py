"""Identify the plant from a record of applied voltage and measured output (``identify``), and the
excitation signals that make a record identify well (``excitation``).

    >>> from sim_core.identify import identify
    >>> ident = identify(t, u, y, preset("demo"), fix={"plant.R": 2.23})
    >>> ident.parameters["plant.J"].value, ident.parameters["plant.J"].ci95
    >>> ident.suggested["lanes.adrc.beta_hat"]
"""

from .fit import MIN_SAMPLES, DataError, Estimate, FitQuality, Identification, identify, suggested
from .groups import CANDIDATES, FIXABLE, GROUPS, groups_of

__all__ = ["CANDIDATES", "FIXABLE", "GROUPS", "MIN_SAMPLES", "DataError", "Estimate", "FitQuality",
           "Identification", "groups_of", "identify", "suggested"]

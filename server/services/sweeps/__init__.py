"""The sweeps of the server (see ``server.services.sweeps.manager``)."""

from server.services.sweeps.manager import MEDIA, SweepManager, check_id, spec_data, sweep_from_spec

__all__ = ["MEDIA", "SweepManager", "check_id", "spec_data", "sweep_from_spec"]

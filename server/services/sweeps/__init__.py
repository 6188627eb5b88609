"""The sweeps of the server: checks a sweep up front, queues it, runs it on a backend (local worker processes or
Dask) and keeps every sweep in the store.

``manager.py`` holds ``SweepManager`` (the queue, a sweep run from a thread, the commands), ``specs.py`` what a
sweep is (its request checked and built, the spec the index keeps), ``views.py`` what the REST answers show of
it and ``tables.py`` its table read back and sent.
"""

from server.services.sweeps.manager import SweepManager
from server.services.sweeps.specs import check_id, spec_data, sweep_from_spec
from server.services.sweeps.tables import MEDIA

__all__ = ["MEDIA", "SweepManager", "check_id", "spec_data", "sweep_from_spec"]

"""The runs of this server: ``RunManager`` (``manager``) and its parts, each of one concern: the active runs
(``active``), writes to the store (``persistence``), placement on the workers (``placement``), the workers' reports
(``reports``), the answers (``views``) and the commands (``commands``)."""

from server.services.runs.active import ActiveRun, check_id, now
from server.services.runs.manager import RunManager
from server.services.runs.persistence import BACKGROUND_NICE
from server.store import ACTIVE, FINISHED

__all__ = ["ACTIVE", "BACKGROUND_NICE", "FINISHED", "ActiveRun", "RunManager", "check_id", "now"]

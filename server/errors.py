"""The server's own errors; ``server.api.errors`` maps each (and sim_core's) to one HTTP status."""

from __future__ import annotations


class ServerError(Exception):
    """Base of the errors the service raises on purpose."""


class NotFound(ServerError, LookupError):
    """No such run or preset."""


class Conflict(ServerError):
    """The request does not fit the run's state (patching a run that is not live, deleting a live run)."""


class LimitReached(ServerError):
    """A configured limit would be exceeded; the message names the limit and its setting."""


class Unauthorized(ServerError):
    """A request or a stream without a valid token (class mode)."""


class Forbidden(ServerError):
    """Another's run or sweep, or what only the teacher may do; the message says whose it is and who may."""


class OutOfBounds(ServerError):
    """A request that can never be accepted (class mode's bounds on a student's run or sweep): the message names
    the bound, its setting and the value asked for."""


class Unavailable(ServerError):
    """The service cannot take the request now (its batch workers cannot start)."""


class StorageError(Unavailable):
    """The data directory cannot be written (read-only, full, gone): the message names the directory and why."""


class TooLarge(ServerError):
    """A request body over the configured limit (``max_body_bytes``)."""

"""The small exception family of pm1r's core; the server maps each to one HTTP status."""


class Pm1rError(Exception):
    """Base of every error the core raises on purpose."""


class ScenarioError(Pm1rError, ValueError):
    """A scenario, override or preset that is not valid: the message names the field, value and range."""


class UnknownPresetError(ScenarioError, KeyError):
    """A preset name that does not exist."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class RunStateError(Pm1rError, RuntimeError):
    """An operation that does not fit the run's state (advancing a finished run, ...)."""

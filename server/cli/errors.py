"""The CLI's own error: what is wrong outside the scenario."""

from __future__ import annotations


class CliError(Exception):
    """An error outside the scenario (a file that cannot be written, a sweep that failed): exit code 1."""

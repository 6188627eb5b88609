"""``pm1r``, the command line: one module per command, the parser and dispatch in ``commands``."""

from .commands import main

__all__ = ["main"]

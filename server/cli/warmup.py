"""``pm1r warmup``: compile the kernels (or load them from numba's cache) now; and the line said before a
command waits for them."""

from __future__ import annotations

import argparse
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.description = ("Compile the simulation kernels, or load them from numba's cache, so that the first run, live "
                     "run or sweep starts at once; says how long it took.")


def say_if_compiling() -> None:
    """A line on stderr before the long wait of a first run after an install: the kernels are not in numba's
    cache yet (asked of the cache itself; nothing is said when it cannot tell)."""
    from sim_core.warmup import kernels_cached

    if kernels_cached() is False:
        print("pm1r: compiling the simulation kernels first (once after an install or an upgrade; "
              "`pm1r warmup` does it ahead) ...", file=sys.stderr, flush=True)


def command(args: argparse.Namespace) -> int:
    import sim_core

    print("pm1r: compiling the simulation kernels (or loading them from numba's cache) ...", end=" ", flush=True)
    print(f"done in {sim_core.warm_up():.1f} s", flush=True)
    return 0

"""``pm1r presets``: the preset scenarios, each with its horizon, lanes and description."""

from __future__ import annotations

import argparse
import textwrap

import sim_core


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.description = "List the preset scenarios."


def command(args: argparse.Namespace) -> int:
    width = max(len(name) for name in sim_core.PRESETS)
    for name in sim_core.PRESETS:
        sc = sim_core.preset(name)
        mark = " (default)" if name == sim_core.DEFAULT_PRESET else ""
        head = f"{name.ljust(width)}  {sc.duration:g} s, lanes {', '.join(sc.lanes)}{mark}"
        print(head)
        print(textwrap.fill(sc.description, width=100, initial_indent=" " * (width + 2),
                            subsequent_indent=" " * (width + 2)))
    return 0

"""Grid axes of a sweep: a dotted path and the values it takes, parsed from the forms the CLI and REST take.

Axis forms (``parse_axis``): ``a:b:n`` n values from a to b inclusive, ``a:b:n:log`` log-spaced,
``v1,v2,...`` a list (each item JSON or a plain string, as ``--set`` reads it), ``[...]`` a JSON list.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ._overrides import parse_value
from .exceptions import ScenarioError

AXIS_FORMS = ("a:b:n (n >= 2 values from a to b inclusive), a:b:n:log (log-spaced, a and b > 0), "
              "v1,v2,... (a list of numbers or strings) or a JSON list [...]")


@dataclass(frozen=True)
class Axis:
    """One grid axis: a dotted path and the values it takes, in order.

    ``kind`` is ``"linear"`` or ``"log"`` for ranges, ``"list"`` for listed values (plots use it).
    """

    path: str
    values: tuple[Any, ...]
    kind: Literal["linear", "log", "list"] = "list"

    def __len__(self) -> int:
        return len(self.values)


def _number(text: str, what: str, path: str, spec: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise ScenarioError(
            f"axis {path} = {_shown(spec)}: {what} {text!r} is not a number; allowed: {AXIS_FORMS}") from None
    if not math.isfinite(x):
        raise ScenarioError(f"axis {path} = {_shown(spec)}: {what} {text!r} is not finite; allowed: {AXIS_FORMS}")
    return x


def _is_int_literal(text: str) -> bool:
    return text.strip().lstrip("+-").isdigit()


def _shown(spec: str) -> str:
    """``spec`` as an error message quotes it: its repr, cut short (a request may carry a megabyte of it)."""
    text = repr(spec[:81])  # (not the whole of it: its repr would cost its size)
    return text if len(spec) <= 80 and len(text) <= 80 else text[:60] + f"... ({len(spec)} characters)'"


def _stripped(path: str, spec: str) -> str:
    text = spec.strip()
    if not text:
        raise ScenarioError(f"axis {path} = {_shown(spec)}: no values; allowed: {AXIS_FORMS}")
    return text


def _json_list(path: str, spec: str, text: str) -> Any:
    """The axis's JSON text parsed (deep nesting is an axis error too, not a RecursionError)."""
    try:
        return json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        raise ScenarioError(f"axis {path} = {_shown(spec)}: not a valid JSON list; allowed: {AXIS_FORMS}") from None


MAX_COUNT_DIGITS = 30  # a range's count with more digits is refused as too large without converting it


def axis_size(path: str, spec: str) -> int:
    """How many values ``spec`` describes, counted from its text without building them: a range's count
    ``n``, a list's length (items between commas), one for a JSON object, a JSON list's length (parsed: its
    text bounds the work). Check it against a limit before ``parse_axis_values`` builds the axis.

    Raises
    ------
    ScenarioError
        For a spec that is not an axis form, naming the axis and the allowed forms (``parse_axis_values``
        names the finer faults).
    """
    text = _stripped(path, spec)
    if text.startswith("["):
        items = _json_list(path, spec, text)
        return len(items) if isinstance(items, list) else 1
    if text.startswith("{"):
        return 1
    if ":" in text and "," not in text:
        parts = text.split(":")
        n_text = parts[2].strip() if len(parts) in (3, 4) else ""
        if not n_text.isdigit() or len(n_text) > MAX_COUNT_DIGITS:
            if n_text.isdigit():
                raise ScenarioError(f"axis {path} = {_shown(spec)}: the count has {len(n_text)} digits; "
                                    f"allowed: an integer >= 2 of at most {MAX_COUNT_DIGITS} digits")
            return 0  # not a range: parse_axis_values says why
        return int(n_text)
    return text.count(",") + 1


def split_axis(text: str) -> tuple[str, str]:
    """``PATH=VALUES`` as ``(path, values)``, as ``pm1r sweep --axis`` takes it."""
    path, sep, spec = text.partition("=")
    if not sep or not path.strip():
        raise ScenarioError(f"axis {_shown(text)}: expected PATH=VALUES, e.g. lanes.adrc.omega=50:600:12; "
                            f"VALUES: {AXIS_FORMS}")
    return path.strip(), spec


def parse_axis_values(path: str, spec: str) -> Axis:
    """The axis ``path`` over the values ``spec`` describes (see the module docstring for the forms).

    Parameters
    ----------
    path : str
        Dotted path of the field, e.g. ``"lanes.adrc.omega"``.
    spec : str
        ``"a:b:n"``, ``"a:b:n:log"``, ``"v1,v2,..."`` or a JSON list.

    Returns
    -------
    Axis
        Range values are floats, or ints when a, b are integers and every value is whole (``1:3:3``).

    Raises
    ------
    ScenarioError
        Naming the axis, the value and the allowed forms.
    """
    text = _stripped(path, spec)
    if text.startswith("["):
        items = _json_list(path, spec, text)
        if not isinstance(items, list) or not items:
            raise ScenarioError(f"axis {path} = {_shown(spec)}: the JSON list is empty; allowed: {AXIS_FORMS}")
        return Axis(path, tuple(items), "list")
    if text.startswith("{"):  # one JSON object (several: a JSON list)
        try:
            return Axis(path, (json.loads(text),), "list")
        except (json.JSONDecodeError, RecursionError):
            raise ScenarioError(f"axis {path} = {_shown(spec)}: not one JSON object; several objects go in a JSON list "
                                f"[{{...}}, {{...}}]; allowed: {AXIS_FORMS}") from None
    if ":" in text and "," not in text:
        parts = text.split(":")
        log = len(parts) == 4 and parts[3].strip() == "log"
        if len(parts) not in (3, 4) or (len(parts) == 4 and not log):
            raise ScenarioError(f"axis {path} = {_shown(spec)}: not a range; allowed: {AXIS_FORMS}")
        a = _number(parts[0], "start", path, spec)
        b = _number(parts[1], "end", path, spec)
        n_text = parts[2].strip()
        if not n_text.isdigit() or len(n_text) > MAX_COUNT_DIGITS or int(n_text) < 2:
            raise ScenarioError(
                f"axis {path} = {_shown(spec)}: the count {_shown(n_text)} must be an integer >= 2; "
                f"allowed: {AXIS_FORMS}")
        n = int(n_text)
        if log:
            if a <= 0 or b <= 0:
                raise ScenarioError(
                    f"axis {path} = {_shown(spec)}: a log range needs a > 0 and b > 0; allowed: {AXIS_FORMS}")
            grid = np.geomspace(a, b, n)
            grid[0], grid[-1] = a, b  # geomspace's ends can be off by an ulp
        else:
            grid = np.linspace(a, b, n)
        if _is_int_literal(parts[0]) and _is_int_literal(parts[1]) and np.all(grid == np.round(grid)):
            return Axis(path, tuple(int(round(v)) for v in grid), "log" if log else "linear")
        return Axis(path, tuple(float(v) for v in grid), "log" if log else "linear")
    items_text = [item.strip() for item in text.split(",")]
    if any(not item for item in items_text):
        raise ScenarioError(f"axis {path} = {_shown(spec)}: an empty item in the list; allowed: {AXIS_FORMS}")
    return Axis(path, tuple(parse_value(item) for item in items_text), "list")


def parse_axis(text: str) -> Axis:
    """An axis from ``PATH=VALUES``, as ``pm1r sweep --axis`` takes it.

    Parameters
    ----------
    text : str
        e.g. ``"lanes.adrc.omega=50:600:12"``, ``"lanes.adrc.n_ext=1,2,3"``, ``"solver=ode4,ode5"``.

    Returns
    -------
    Axis
        ``parse_axis("lanes.adrc.omega=50:600:12")`` is ``Axis("lanes.adrc.omega", (50, 100, ..., 600),
        "linear")``.
    """
    path, spec = split_axis(text)
    return parse_axis_values(path, spec)


__all__ = ["AXIS_FORMS", "MAX_COUNT_DIGITS", "Axis", "axis_size", "parse_axis", "parse_axis_values", "split_axis"]

"""One override mechanism for the CLI (--set), the REST API and the Python API: dotted paths.

``{"lanes.adrc.omega": 200, "disturbance.amplitude": 5, "reference.extra.0.amplitude": 0.1}`` sets fields of a
scenario's plain-data form; the result is validated like any new scenario. ``lanes.<name>`` set to an object
adds or replaces a lane, set to ``None`` removes it; setting ``lanes.<name>.controller`` starts that lane
afresh with the new controller's defaults.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping
from typing import Any

from .exceptions import ScenarioError


def parse_value(text: str) -> Any:
    """A CLI value: JSON if it parses (numbers, true/false/null, objects), else the plain string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_assignment(text: str) -> tuple[str, Any]:
    """'lanes.adrc.omega=200' -> ('lanes.adrc.omega', 200)."""
    path, sep, value = text.partition("=")
    if not sep or not path.strip():
        raise ScenarioError(f"--set {text!r}: expected PATH=VALUE, e.g. lanes.adrc.omega=200")
    return path.strip(), parse_value(value.strip())


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``data`` with each dotted path set; unknown paths raise ScenarioError naming them."""
    out: dict[str, Any] = copy.deepcopy(dict(data))
    for path, value in overrides.items():
        parts = path.split(".")
        if not path or any(not p for p in parts):
            raise ScenarioError(f"{path!r}: not a dotted path like 'lanes.adrc.omega'")
        node: Any = out
        for depth, part in enumerate(parts[:-1]):
            node = _child(node, part, parts[: depth + 1], path)
        last = parts[-1]
        if isinstance(node, list):
            index = _index(node, last, path)
            node[index] = value
        elif isinstance(node, dict):
            in_lanes = len(parts) == 2 and parts[0] == "lanes"
            if in_lanes and value is None:
                if last not in node:
                    raise ScenarioError(f"{path}: there is no lane {last!r} (lanes: {', '.join(node)})")
                del node[last]
            elif len(parts) == 3 and parts[0] == "lanes" and last == "controller":
                node.clear()
                node["controller"] = value
            elif last in node or in_lanes or (len(parts) == 3 and parts[0] == "lanes"):
                node[last] = value  # a lane's fields are checked by its controller's model
            else:
                raise ScenarioError(f"{path} = {value!r}: unknown field {last!r}; known: {', '.join(node)}")
        else:
            raise ScenarioError(f"{path}: {'.'.join(parts[:-1])} is a value, not an object")
    return out


def lookup(data: Mapping[str, Any], path: str) -> Any:
    """The value at the dotted ``path`` of ``data``; an unknown path raises ScenarioError naming it."""
    parts = path.split(".")
    if not path or any(not p for p in parts):
        raise ScenarioError(f"{path!r}: not a dotted path like 'lanes.adrc.omega'")
    node: Any = data
    for depth, part in enumerate(parts):
        node = _child(node, part, parts[: depth + 1], path)
    return node


def _index(node: list[Any], part: str, path: str) -> int:
    try:
        index = int(part)
    except ValueError:
        raise ScenarioError(f"{path}: {part!r} must be a list index 0..{len(node) - 1}") from None
    if not 0 <= index < len(node):
        raise ScenarioError(f"{path}: index {index} is out of range 0..{len(node) - 1}")
    return index


def _child(node: Any, part: str, prefix: list[str], path: str) -> Any:
    if isinstance(node, list):
        return node[_index(node, part, path)]
    if isinstance(node, dict):
        if part not in node:
            where = ".".join(prefix)
            if prefix[:1] == ["lanes"] and len(prefix) == 2:
                raise ScenarioError(f"{path}: there is no lane {part!r} (lanes: {', '.join(node)})")
            raise ScenarioError(f"{path}: unknown field {where!r}; known: {', '.join(node)}")
        return node[part]
    raise ScenarioError(f"{path}: {'.'.join(prefix[:-1])} is a value, not an object")

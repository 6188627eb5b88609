"""Turn pydantic's validation errors into one ScenarioError naming field, value and allowed range."""

from __future__ import annotations

from typing import Any

import annotated_types as at
from pydantic import BaseModel, ValidationError

from .exceptions import ScenarioError

Loc = tuple[int | str, ...]
SHOWN = 80  # characters of a value an error message quotes
_BIG_INT_BITS = 1024  # an int longer than this is described by its size, not written out


def shown(value: Any, width: int = SHOWN) -> str:
    """``repr(value)`` cut to ``width`` characters (``...`` at the end), built from no more of ``value`` than that:
    a request may carry a list of a million items, a megabyte of text or an integer of thousands of digits, and
    describing it must not cost its size."""
    text = _prefix(value, width + 1)
    return text if len(text) <= width else text[: width - 3] + "..."


def _prefix(value: Any, budget: int) -> str:
    """``repr(value)``, or a prefix of it at least ``budget`` characters long (each item of a list or a dict gets
    the room its predecessors left: a deeply nested one is cut after ``budget`` levels)."""
    if budget <= 0:
        return ""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > _BIG_INT_BITS:
        return f"<an integer of about {int(value.bit_length() * 0.30103) + 1} digits>"
    if isinstance(value, str | bytes | bytearray) and len(value) > budget:
        return repr(value[:budget])
    keyed = type(value) is dict
    if keyed:
        opening, closing, items = "{", "}", iter(value.items())
    elif type(value) in (list, tuple):
        opening, closing = ("[", "]") if type(value) is list else ("(", ",)" if len(value) == 1 else ")")
        items = ((None, v) for v in value)
    else:  # a number, a short text, None (pydantic's inputs are JSON values; anything else shows its own repr)
        return repr(value)
    out = opening
    for key, item in items:
        if len(out) > 1:
            out += ", "
        if keyed:
            out += _prefix(key, budget - len(out)) + ": "
        out += _prefix(item, budget - len(out))
        if len(out) >= budget:
            return out
    return out + closing


def _bounds(model: type[BaseModel], loc: Loc) -> str:
    """'; allowed: 0 < J <= 1000000.0 (description)' for a plain bounded field of a model, else ''."""
    cls: Any = model
    field = None
    for part in loc:
        if not (isinstance(cls, type) and issubclass(cls, BaseModel) and isinstance(part, str)):
            return ""
        field = cls.model_fields.get(part)
        if field is None:
            return ""
        cls = field.annotation
    if field is None:
        return ""
    lo = hi = ""
    for meta in field.metadata:
        if isinstance(meta, at.Gt):
            lo = f"{meta.gt} < "
        elif isinstance(meta, at.Ge):
            lo = f"{meta.ge} <= "
        elif isinstance(meta, at.Lt):
            hi = f" < {meta.lt}"
        elif isinstance(meta, at.Le):
            hi = f" <= {meta.le}"
    desc = f" ({field.description})" if field.description else ""
    if not (lo or hi):
        return f"; {loc[-1]}{desc}" if desc else ""
    return f"; allowed: {lo}{loc[-1]}{hi}{desc}"


def scenario_error(exc: ValidationError, model: type[BaseModel]) -> ScenarioError:
    """One readable error for all of pydantic's, with dotted paths as the override mechanism spells them."""
    from .controllers import CONTROLLERS

    lines = []
    for err in exc.errors():
        loc: Loc = tuple(err["loc"])
        lookup_model: type[BaseModel] = model
        lookup_loc = loc
        # lanes.<name>.<tag>.field: pydantic adds the discriminator tag; the dotted path does not have it
        if len(loc) >= 3 and loc[0] == "lanes" and loc[2] in CONTROLLERS:
            lookup_model, lookup_loc = CONTROLLERS[str(loc[2])], loc[3:]  # type: ignore[assignment]
            loc = loc[:2] + loc[3:]
        path = ".".join(str(p) for p in loc) or "(scenario)"
        value = err.get("input")
        quoted = "(missing)" if err["type"] == "missing" else shown(value)
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown field"
        if not loc:  # a check across fields: its message names them
            lines.append(msg)
            continue
        lines.append(f"{path} = {quoted}: {msg}{_bounds(lookup_model, lookup_loc)}")
    return ScenarioError("; ".join(lines))

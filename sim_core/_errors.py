"""Turn pydantic's validation errors into one ScenarioError naming field, value and allowed range."""

from __future__ import annotations

from typing import Any

import annotated_types as at
from pydantic import BaseModel, ValidationError

from .exceptions import ScenarioError

Loc = tuple[int | str, ...]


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
        shown = "(missing)" if err["type"] == "missing" else repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown field"
        if not loc:  # a check across fields: its message names them
            lines.append(msg)
            continue
        lines.append(f"{path} = {shown}: {msg}{_bounds(lookup_model, lookup_loc)}")
    return ScenarioError("; ".join(lines))

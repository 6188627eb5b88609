"""GET /api/presets and /api/presets/{name}."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from server.api.errors import documented
from server.models import PresetSummary
from server.services import presets

router = APIRouter(prefix="/presets", tags=["presets"])


@router.get("", response_model=list[PresetSummary])
def list_presets() -> list[PresetSummary]:
    """Every preset scenario with its description."""
    return presets.summaries()


@router.get("/{name}", responses=documented(404))
def get_preset(name: str) -> dict[str, Any]:
    """The full scenario of one preset."""
    return presets.scenario(name)

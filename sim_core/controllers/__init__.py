"""Controllers: each a validated configuration; the engine runs them sample by sample."""

from typing import Annotated

from pydantic import Field

from .adrc import ADRC
from .mfc import MFC
from .pd import PD

Lane = Annotated[ADRC | MFC | PD, Field(discriminator="controller")]
CONTROLLERS = {"adrc": ADRC, "mfc": MFC, "pd": PD}

__all__ = ["ADRC", "CONTROLLERS", "MFC", "PD", "Lane"]

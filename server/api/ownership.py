"""Whose runs and sweeps a caller may read or change: route dependencies that refuse another's with 403 (the
message says whose it is and who may), before the route does anything."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path, Request
from starlette.requests import HTTPConnection

from server.access import Caller
from server.api.deps import AccessDep, CallerDep
from server.errors import Forbidden, NotFound
from server.services.runs import RunManager
from server.services.sweeps import SweepManager
from server.services.tunes import TuneManager

RunId = Annotated[str, Path(pattern=r"^[0-9a-f]{16}$", description="run id: 16 hex digits")]
SweepId = Annotated[str, Path(pattern=r"^[0-9a-f]{16}$", description="sweep id: 16 hex digits")]
TuneId = Annotated[str, Path(pattern=r"^[0-9a-f]{16}$", description="tune id: 16 hex digits")]


def refusal(kind: str, item_id: str, owner_name: str | None, verb: str) -> Forbidden:
    whose = owner_name or "no one"
    return Forbidden(f"{kind} {item_id} belongs to {whose}: only {whose} or the teacher may {verb} it")


def _check(kind: str, owners: RunManager | SweepManager | TuneManager, caller: Caller, item_id: str,
           change: bool) -> None:
    """403 if the caller may not see (or change) the run or sweep; no such one: left to the route (a 404 after
    the route's own checks of its query)."""
    try:
        owner = owners.owner_of(item_id)
    except NotFound:
        return
    if not (caller.may_change(owner) if change else caller.may_read(owner)):
        raise refusal(kind, item_id, owners.owner_name(owner), "change" if change else "see")


def check_run(request: HTTPConnection, caller: Caller, run_id: str, change: bool) -> None:
    _check("run", request.app.state.manager, caller, run_id, change)


def check_sweep(request: HTTPConnection, caller: Caller, sweep_id: str, change: bool) -> None:
    _check("sweep", request.app.state.sweeps, caller, sweep_id, change)


def check_tune(request: HTTPConnection, caller: Caller, tune_id: str) -> None:
    """A tune is its owner's alone (a student sees and cancels only their own; the teacher every one)."""
    _check("tune", request.app.state.tunes, caller, tune_id, change=True)


async def tune_owner(tune_id: TuneId, request: Request, caller: CallerDep) -> Caller:
    check_tune(request, caller, tune_id)
    return caller


async def run_reader(run_id: RunId, request: Request, caller: CallerDep) -> Caller:
    check_run(request, caller, run_id, change=False)
    return caller


async def run_changer(run_id: RunId, request: Request, caller: CallerDep) -> Caller:
    check_run(request, caller, run_id, change=True)
    return caller


async def sweep_reader(sweep_id: SweepId, request: Request, caller: CallerDep) -> Caller:
    check_sweep(request, caller, sweep_id, change=False)
    return caller


async def sweep_changer(sweep_id: SweepId, request: Request, caller: CallerDep) -> Caller:
    check_sweep(request, caller, sweep_id, change=True)
    return caller


async def controls_unlocked(caller: CallerDep, access: AccessDep) -> Caller:
    """403 for a student whose class's controls the teacher has locked (``POST /api/classes/{id}/push``)."""
    if caller.role == "student" and caller.class_id is not None and access.roster.state_of(caller.class_id).locked:
        raise Forbidden(f"the teacher has locked the controls of class {access.roster.get(caller.class_id).name!r}: "
                        "changes to a live run wait until they unlock them")
    return caller


ReadsRun = Depends(run_reader)
ChangesRun = Depends(run_changer)
ReadsSweep = Depends(sweep_reader)
ChangesSweep = Depends(sweep_changer)
ControlsUnlocked = Depends(controls_unlocked)
OwnsTune = Depends(tune_owner)

"""The lock files (``requirements/*.txt``, written by ``make lock``): each pins every package it names to one version
with its hashes, within the ranges ``pyproject.toml`` declares, the sets agree with each other, and they are what this
environment has installed (``make run`` and ``make test`` install from them, and so does the Docker image)."""

from __future__ import annotations

import re
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

REPO = Path(__file__).resolve().parents[1]
LOCKS = {"run": [], "test": ["test"], "bench": ["bench"]}  # lock file: the extras it holds beside the runtime's
# the platform the locks are resolved for (the Makefile's LOCK_FLAGS): markers are evaluated for it
PLATFORM = {"python_version": "3.11", "python_full_version": "3.11.0", "sys_platform": "linux",
            "platform_system": "Linux", "platform_machine": "x86_64", "os_name": "posix",
            "implementation_name": "cpython", "platform_python_implementation": "CPython"}
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)((?:\s+--hash=sha256:[0-9a-f]{64})+)\s*$")


def pins(name: str) -> dict[str, tuple[str, int]]:
    """package -> (version, number of hashes) of ``requirements/<name>.txt``."""
    text = (REPO / "requirements" / f"{name}.txt").read_text()
    entries = [e for e in re.sub(r"\\\n", " ", text).splitlines() if e.strip() and not e.lstrip().startswith("#")]
    out: dict[str, tuple[str, int]] = {}
    for entry in entries:
        m = PIN.match(entry)
        assert m, f"requirements/{name}.txt: {entry[:100]!r} is not name==version with its sha256 hashes"
        out[canonicalize_name(m.group(1))] = (m.group(2), m.group(3).count("--hash="))
    return out


def declared(extras: list[str]) -> list[Requirement]:
    """The runtime requirements of pyproject.toml and those of ``extras``, those that apply to the platform."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    lines = [*project["dependencies"], *(d for e in extras for d in project["optional-dependencies"][e])]
    reqs = [Requirement(line.split("#", 1)[0]) for line in lines]
    return [r for r in reqs if r.marker is None or r.marker.evaluate(PLATFORM)]


@pytest.mark.parametrize("lock", LOCKS)
def test_a_lock_pins_what_pyproject_declares_within_its_ranges(lock: str) -> None:
    pinned = pins(lock)
    assert pinned and all(hashes >= 1 for _, hashes in pinned.values())
    for req in declared(LOCKS[lock]):
        name = canonicalize_name(req.name)
        assert name in pinned, f"{req} is not in requirements/{lock}.txt: run `make lock`"
        assert req.specifier.contains(Version(pinned[name][0]), prereleases=True), \
            f"requirements/{lock}.txt pins {name}=={pinned[name][0]}, outside {req}: run `make lock`"


def test_the_locks_agree_on_every_package_they_share() -> None:
    locked = {lock: pins(lock) for lock in LOCKS}
    for lock, pinned in locked.items():
        assert set(locked["run"]) <= set(pinned), f"requirements/{lock}.txt leaves out runtime packages"
        for other, theirs in locked.items():
            differ = {n: (v, theirs[n][0]) for n, (v, _) in pinned.items() if n in theirs and theirs[n][0] != v}
            assert not differ, f"requirements/{lock}.txt and {other}.txt pin different versions: {differ}"


def test_this_environment_has_the_test_lock_installed() -> None:
    """What the suite runs on is the lock's, package by package (``make test`` installs it)."""
    wrong = {}
    for name, (version, _) in pins("test").items():
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            installed = "not installed"
        if installed != version:
            wrong[name] = f"{installed}, locked {version}"
    assert not wrong, f"this environment is not requirements/test.txt (make .venv/.installed-test): {wrong}"

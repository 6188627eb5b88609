"""The server reaches no private attribute of another package (FastAPI, Starlette, uvicorn, pydantic, Rerun...):
a private name (``x._name``) that ``server/`` reads, writes or calls is one that ``server/`` or ``sim_core/`` defines,
or else a release of the package it belongs to may rename it and break the server without a word."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
OURS = ("sim_core", "server")
# the standard library's, whose documented or long-standing behaviour the server relies on on purpose
ALLOWED = {
    "os._exit": "documented: leave at once, without running the interpreter's shutdown",
    "atexit._run_exitfuncs": "the resident process runs the command's exit handlers before its os._exit",
}


def _sources(package: str) -> list[Path]:
    return sorted((REPO / package).rglob("*.py"))


def _defined() -> set[str]:
    """Every name our own code defines: modules, functions, classes, variables, arguments, imports, and the
    attributes it sets on ``self`` or ``cls``."""
    names: set[str] = set()
    for path in (p for package in OURS for p in _sources(package)):
        names.add(path.stem)
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                names.add(node.name)
            elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                names.add(node.id)
            elif isinstance(node, ast.arg):
                names.add(node.arg)
            elif isinstance(node, ast.alias):
                names.add((node.asname or node.name).split(".")[0])
            elif (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store)
                  and isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                names.add(node.attr)
    return names


def test_the_server_uses_no_private_attribute_it_does_not_define() -> None:
    """(An attribute set on another object, ``request._json = ...``, is not one that our code defines.)"""
    defined = _defined()
    foreign = [f"{path.relative_to(REPO)}:{node.lineno}: {ast.unparse(node)}"
               for path in _sources("server") for node in ast.walk(ast.parse(path.read_text(), str(path)))
               if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
               and node.attr not in defined and ast.unparse(node) not in ALLOWED]
    assert foreign == [], "private attributes of other packages:\n" + "\n".join(foreign)

"""MkDocs hooks: the pages that are generated from the code at build time, so that they can never be stale.

- ``<!-- OPENAPI_ENDPOINTS -->`` in a page becomes a table of every operation of the server's OpenAPI schema
  (``server.main.create_app().openapi()``, built without starting the app), and the schema itself is shipped
  beside the site as ``openapi.json``.
- ``<!-- CLI_HELP -->`` becomes the ``--help`` of ``pm1r`` and of each of its subcommands.
- ``<!-- README -->`` (the home page) becomes the repository's README.md, its ``docs/`` links made the site's.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import sys
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

# this checkout's packages, not those of whichever checkout is installed in the venv
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

_schema: dict[str, Any] | None = None


def _openapi() -> dict[str, Any]:
    global _schema
    if _schema is None:
        from server.main import create_app

        _schema = create_app().openapi()
    return _schema


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def _endpoints_markdown(schema: dict[str, Any]) -> str:
    rows = ["| method | path | what | parameters | answers |", "|---|---|---|---|---|"]
    for path, item in schema.get("paths", {}).items():
        for method, op in item.items():
            if method not in {"get", "post", "put", "patch", "delete"}:
                continue
            what = op.get("description", "").split("\n\n")[0] or op.get("summary", "")
            params = ", ".join(f"`{p['name']}`" for p in op.get("parameters", []) if p.get("in") == "query")
            if "requestBody" in op:
                params = ", ".join(filter(None, ["JSON body", params]))
            answers = ", ".join(sorted(op.get("responses", {})))
            rows.append(f"| `{method.upper()}` | `{path}` | {_cell(what)} | {params} | {answers} |")
    info = schema.get("info", {})
    head = (f"{len(rows) - 2} operations of *{info.get('title', '')}* {info.get('version', '')}, "
            f"OpenAPI {schema.get('openapi', '')}. The whole schema: [openapi.json](openapi.json).\n\n")
    return head + "\n".join(rows) + "\n"


def _help(argv: list[str]) -> str:
    from server.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        main(argv)
    return out.getvalue().rstrip()


def _subcommands() -> list[str]:
    text = _help(["--help"])
    found = re.search(r"\{([\w,-]+)\}", text)  # argparse's "{run,reproduce,...}" in the usage
    if found:
        return found.group(1).split(",")
    return re.findall(r"^    (\w[\w-]*)", text, flags=re.M)  # or the indented list of commands


def _cli_markdown() -> str:
    os.environ.setdefault("COLUMNS", "110")  # argparse wraps at the terminal's width: make it fixed
    parts = ["### `pm1r`\n\n```text\n" + _help(["--help"]) + "\n```\n"]
    for cmd in _subcommands():
        parts.append(f"### `pm1r {cmd}`\n\n```text\n" + _help([cmd, "--help"]) + "\n```\n")
    return "\n".join(parts)


def _readme_markdown() -> str:
    text = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    return re.sub(r"\]\(docs/", "](", text)


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    if "<!-- README -->" in markdown:
        markdown = markdown.replace("<!-- README -->", _readme_markdown())
    if "<!-- OPENAPI_ENDPOINTS -->" in markdown:
        markdown = markdown.replace("<!-- OPENAPI_ENDPOINTS -->", _endpoints_markdown(_openapi()))
    if "<!-- CLI_HELP -->" in markdown:
        markdown = markdown.replace("<!-- CLI_HELP -->", _cli_markdown())
    return markdown


def on_files(files: Files, config: Any, **kwargs: Any) -> Files:
    files.append(File.generated(config, "openapi.json", content=json.dumps(_openapi(), indent=2) + "\n"))
    return files

"""The README is a short front door and the documentation site builds: ``mkdocs build --strict`` passes (no broken
page, link, anchor or API reference), the generated pages carry what the code serves, and every ``make`` target
and ``pm1r`` command the README and the docs name exists."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from server.config import Settings
from server.main import create_app

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
DOCS = REPO / "docs"
MAX_README_LINES = 200


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "NO_MKDOCS_2_WARNING": "1", "COLUMNS": "110"}


def _code(markdown: str) -> str:
    """The text of a page's fenced code blocks (without their comments) and inline code spans: where commands
    are named."""
    fenced = [re.sub(r"(^|\s)#.*$", "", block, flags=re.M)
              for block in re.findall(r"^```[^\n]*\n(.*?)^```", markdown, flags=re.M | re.S)]
    rest = re.sub(r"^```[^\n]*\n.*?^```", "", markdown, flags=re.M | re.S)
    return "\n".join(fenced + re.findall(r"`([^`\n]+)`", rest))


def _pages() -> list[Path]:
    return [README, *sorted(DOCS.rglob("*.md"))]


def _makefile_targets() -> set[str]:
    text = (REPO / "Makefile").read_text()
    targets = set(re.findall(r"^([A-Za-z][\w-]*)\s*:(?!=)", text, flags=re.M))
    for phony in re.findall(r"^\.PHONY:(.*)$", text, flags=re.M):
        targets.update(phony.split())
    return targets


def _pm1r_commands() -> set[str]:
    out = subprocess.run([sys.executable, "-m", "server.cli", "--help"], cwd=REPO, env=_env(),
                         capture_output=True, text=True, timeout=60, check=True).stdout
    listed = re.search(r"\{([\w,-]+)\}", out)  # argparse's usage line: {run,reproduce,...}
    commands = set(listed.group(1).split(",")) if listed else set()
    commands |= set(re.findall(r"^    ([a-z][\w-]*)\b", out, flags=re.M))  # the indented list of commands
    return commands


# ---------------------------------------------------------------------------------------- the README


def test_readme_is_a_short_front_door() -> None:
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_README_LINES, f"README.md has {len(lines)} lines; at most {MAX_README_LINES}"
    text = "\n".join(lines)
    for must in ("make run", "make test", "docs/dashboard.png"):
        assert must in text, f"README.md does not mention {must!r}"


def test_readme_links_to_pages_that_exist() -> None:
    links = re.findall(r"\]\((docs/[^)#\s]+)", README.read_text())
    assert links, "README.md links to no docs page"
    missing = [link for link in links if not (REPO / link).is_file()]
    assert not missing, f"README.md links to missing files: {missing}"


@pytest.mark.parametrize("page", _pages(), ids=lambda p: str(p.relative_to(REPO)))
def test_named_make_targets_exist(page: Path) -> None:
    named = set(re.findall(r"(?<![\w/.-])make ([a-z][\w-]*)", _code(page.read_text())))
    unknown = named - _makefile_targets()
    assert not unknown, f"{page.name} names make targets the Makefile lacks: {sorted(unknown)}"


def test_named_pm1r_commands_exist() -> None:
    commands = _pm1r_commands()
    assert {"run", "serve"} <= commands, f"could not read the subcommands from pm1r --help: {commands}"
    for page in _pages():
        named = set(re.findall(r"(?<![\w-])pm1r ([a-z][\w-]*)", _code(page.read_text())))
        unknown = named - commands
        assert not unknown, f"{page.relative_to(REPO)} names pm1r commands that do not exist: {sorted(unknown)}"


def test_settings_table_names_every_setting() -> None:
    text = (DOCS / "rest-api.md").read_text()
    table = text[text.index("## Settings"):text.index("## Errors")]
    documented = set(re.findall(r"`(PM1R_[A-Z_]+)`", table))
    prefix = str(Settings.model_config.get("env_prefix", "")).upper()
    settings, old_names = set(), set()
    for name, field in Settings.model_fields.items():
        choices = getattr(field.validation_alias, "choices", None)
        names = [str(c) for c in choices] if choices else [prefix + name.upper()]
        settings.add(names[0])  # a field's environment variable, and its old names after it
        old_names |= set(names[1:])
    assert settings - documented == set(), f"settings missing from docs/rest-api.md: {sorted(settings - documented)}"
    unknown = documented - settings - old_names
    assert unknown == set(), f"docs/rest-api.md names unknown settings: {sorted(unknown)}"


# ---------------------------------------------------------------------------------------- the site


def _nav_files(nav: list[object]) -> list[str]:
    files: list[str] = []
    for item in nav:
        if isinstance(item, str):
            files.append(item)
        elif isinstance(item, dict):
            for value in item.values():
                files.extend(_nav_files(value) if isinstance(value, list) else [value])
    return files


def test_nav_lists_every_page() -> None:
    config = yaml.safe_load((REPO / "mkdocs.yml").read_text())
    listed = set(_nav_files(config["nav"]))
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")}
    assert pages - listed == set(), f"pages missing from mkdocs.yml's nav: {sorted(pages - listed)}"
    assert listed - pages == set(), f"nav entries without a page: {sorted(listed - pages)}"


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("site")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
                          cwd=REPO, env=_env(), capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stdout}\n{done.stderr}"
    return out


def test_site_builds_strict(site: Path) -> None:
    assert (site / "index.html").is_file()
    for page in DOCS.rglob("*.md"):
        rel = page.relative_to(DOCS).with_suffix("")
        built = site / ("index.html" if rel.name == "index" else rel / "index.html")
        assert built.is_file(), f"{page.relative_to(REPO)} was not built into {built}"


def test_site_renders_the_openapi_schema_of_the_code(site: Path) -> None:
    schema = create_app().openapi()
    page = (site / "openapi" / "index.html").read_text()
    for path, item in schema["paths"].items():
        shown = path.replace("{", "&#123;").replace("}", "&#125;")
        assert path in page or shown in page, f"the endpoints page lacks {path}"
        for method in item:
            assert f"{method.upper()}</code>" in page, f"the endpoints page lacks {method.upper()}"
    assert (site / "openapi.json").read_text().count('"operationId"') == sum(len(i) for i in schema["paths"].values())


def test_site_documents_the_public_python_api(site: Path) -> None:
    page = (site / "python-api" / "index.html").read_text()
    for name in ("simulate", "simulate_many", "Run", "Result", "LaneResult", "Scenario", "preset", "Sweep",
                 "run_sweep", "lane_metrics", "warm_up"):
        assert f'id="sim_core.{name}"' in page, f"the Python API page does not document sim_core.{name}"
    assert 'id="sim_core.analysis.analyze"' in page


def test_site_shows_every_pm1r_command(site: Path) -> None:
    page = (site / "cli" / "index.html").read_text()
    for command in _pm1r_commands():
        assert f"pm1r {command}" in page, f"the CLI page lacks pm1r {command}"

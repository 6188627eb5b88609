"""What a newcomer meets first on the command line: `pm1r --help` without loading the simulator, and a line on
stderr before the kernels are compiled."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from server.cli import main
from server.cli.commands import COMMAND_HELP, build_parser

REPO = Path(__file__).resolve().parents[2]


def python(code: str, **env: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO), **env}, timeout=120)
    return done.stdout


def test_the_list_of_commands_is_the_full_parsers_and_loads_no_simulator() -> None:
    for name in COMMAND_HELP:  # the list is the same whichever command's options are built
        assert build_parser().format_help() == build_parser(name).format_help()
    out = python("import sys; from server.cli import main; code = main(['--help']); "
                 "print(code, 'numba' in sys.modules, 'sim_core' in sys.modules)")
    assert out.splitlines()[-1] == "0 False False"
    assert "sweep     run a parameter sweep" in out


def test_a_command_imports_only_what_it_needs() -> None:
    """pm1r run loads the simulator, not the server (FastAPI, the API's models) nor the other commands."""
    out = python("import sys; from server.cli import main; code = main(['run', '--duration', '0.01']); "
                 "print(code, sorted(m for m in ('fastapi', 'server.models', 'server.services', 'matplotlib', "
                 "'pyarrow', 'rerun', 'server.cli.sweep', 'server.cli.serve') if m in sys.modules), "
                 "'sim_core' in sys.modules)")
    assert out.splitlines()[-1] == "0 [] True"


def test_version_is_the_simulators(capsys: pytest.CaptureFixture[str]) -> None:
    import sim_core

    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"pm1r {sim_core.__version__}\n"


def test_no_command_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "the following arguments are required: COMMAND" in capsys.readouterr().err


@pytest.mark.parametrize(("cached", "said"), [(False, True), (True, False), (None, False)])
def test_a_run_says_so_before_it_compiles_the_kernels(monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str], cached: bool | None,
                                                      said: bool) -> None:
    import sim_core.warmup

    monkeypatch.setattr(sim_core.warmup, "kernels_cached", lambda: cached)
    assert main(["run", "--duration", "0.01"]) == 0
    err = capsys.readouterr().err
    assert ("compiling the simulation kernels first" in err) is said


def test_the_cache_check_sees_the_kernels_and_an_empty_cache(tmp_path: Path) -> None:
    from sim_core.warmup import kernels_cached, warm_up

    warm_up()  # (the suite's conftest did; loading them again is quick)
    assert kernels_cached() is True
    code = "from sim_core.warmup import kernels_cached; print(kernels_cached())"
    assert python(code, NUMBA_CACHE_DIR=str(tmp_path)).strip() == "False"

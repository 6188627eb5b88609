"""The house as read from the door (docs/layout.md): modules of one noun, each short enough to read, and the
server's layers as packages, few modules left loose beside them."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MAX_LINES = 500
# the compiled kernels: each one function that LLVM optimises whole, longer than a screen by nature
KERNELS = {"sim_core/_kernel.py", "sim_core/_block.py"}
MAX_LOOSE_IN_SERVER = 8


def _lines(path: Path) -> int:
    return len(path.read_text().splitlines())


def test_no_module_is_longer_than_500_lines_but_the_compiled_kernels() -> None:
    long = {str(p.relative_to(REPO)): n for pkg in ("sim_core", "server") for p in sorted((REPO / pkg).rglob("*.py"))
            if str(p.relative_to(REPO)) not in KERNELS and (n := _lines(p)) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines (split them by noun): {long}"
    assert all((REPO / k).is_file() for k in KERNELS), "a kernel moved: update KERNELS"


def test_the_server_keeps_its_layers_in_packages() -> None:
    loose = sorted(p.name for p in (REPO / "server").glob("*.py") if p.name != "__init__.py")
    assert len(loose) <= MAX_LOOSE_IN_SERVER, f"{len(loose)} modules loose in server/ (at most " \
        f"{MAX_LOOSE_IN_SERVER}: put them in its packages): {loose}"
    for package in ("api", "cli", "lessons", "recording", "services", "store", "workers"):
        assert (REPO / "server" / package / "__init__.py").is_file(), package

"""Take out of the image's virtual environment what it does not use at run time; print what each part saved.

    python docker/slim.py /opt/pm1r            (in the Dockerfile's build stage; strip is binutils')

What goes (docs/docker.md has the sizes, part by part): the debug symbols of the compiled libraries and of the
Rerun viewer, pip and setuptools (nothing is installed at run time), pyarrow's Arrow Flight (RPC) and S3
libraries (optional modules nothing here imports: pyarrow.fs leaves S3 out when its module is missing), C and
C++ headers, Cython sources and the packages' test suites. What stays is what ``pm1r serve`` (Parquet signals,
recordings, sweeps on Dask), ``--rerun``'s viewer and ``pm1r reproduce`` use; ``make docker-check`` runs them.

A library is stripped only where the stripped copy still loads: ``strip`` breaks some of the libraries that
auditwheel patched with patchelf (numpy's OpenBLAS: "ELF load command address/offset not page-aligned"), and
those keep their symbols.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path

LOADS = "import ctypes, sys; ctypes.CDLL(sys.argv[1])"
PYARROW = ["libarrow_flight.so*", "libarrow_python_flight.so*", "_flight.*.so", "libarrow_s3.so*", "_s3fs.*.so",
           "_pyarrow_cpp_tests.*", "include", "src", "tests", "includes"]
SOURCES = ["*.pyx", "*.pxd", "*.pxi", "*.h", "*.hpp"]
TESTED = ["numba", "numpy", "llvmlite", "matplotlib", "pyarrow", "PIL", "fontTools", "kiwisolver", "contourpy",
          "scipy", "control"]  # (scipy and control: should they become dependencies)


def say(text: str) -> None:
    sys.stdout.write(text + "\n")


def size(paths: Iterable[Path]) -> int:
    total = 0
    for p in paths:
        if p.is_symlink() or p.is_file():
            total += p.lstat().st_size
        elif p.is_dir():
            total += sum(f.lstat().st_size for f in p.rglob("*") if f.is_symlink() or f.is_file())
    return total


def remove(paths: Iterable[Path]) -> int:
    paths = list(paths)
    freed = size(paths)
    for p in paths:
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink(missing_ok=True)
    return freed


def loads(path: Path, executable: bool) -> bool:
    command = [str(path), "--version"] if executable else [sys.executable, "-c", LOADS, str(path)]
    return subprocess.run(command, capture_output=True, timeout=120).returncode == 0


def strip(path: Path, executable: bool = False) -> tuple[int, bool]:
    """(bytes freed, whether it was stripped): the stripped copy replaces the file only if it still loads."""
    if not loads(path, executable):
        return 0, False  # not loadable on its own (it needs a module loaded first): left as it is
    tmp = path.with_name(path.name + ".stripped")
    if subprocess.run(["strip", "--strip-unneeded", "-o", str(tmp), str(path)], capture_output=True).returncode:
        tmp.unlink(missing_ok=True)
        return 0, False
    shutil.copymode(path, tmp)
    if not loads(tmp, executable):
        tmp.unlink()
        return 0, False
    freed = path.stat().st_size - tmp.stat().st_size
    tmp.replace(path)
    return freed, True


def main(venv: Path) -> None:
    (site,) = venv.glob("lib/python3.*/site-packages")
    before = size([venv])
    saved: dict[str, int] = {}
    pip = subprocess.run([str(venv / "bin/python"), "-m", "pip", "uninstall", "--yes", "--quiet", "pip",
                          "setuptools"], capture_output=True, text=True)
    if pip.returncode:
        raise SystemExit(f"pip uninstall: {pip.stderr}")
    saved["pip, setuptools"] = before - size([venv])
    saved["pyarrow: Flight, S3, headers, tests"] = remove(p for pat in PYARROW for p in (site / "pyarrow").glob(pat))
    saved["Cython sources, C/C++ headers"] = remove(p for pat in SOURCES for p in site.rglob(pat) if p.is_file())
    saved["test suites"] = remove(p for pkg in TESTED for p in (site / pkg).rglob("tests")
                                  if p.is_dir() and "tests" not in p.relative_to(site).parts[:-1])
    stripped, kept = 0, []
    libraries = sorted(p for p in site.rglob("*.so*") if p.is_file() and not p.is_symlink())
    for lib in libraries:
        freed, done = strip(lib)
        stripped += freed
        if not done:
            kept.append(lib)
    viewer, _ = strip(site / "rerun_cli" / "rerun", executable=True)
    saved["debug symbols: the Rerun viewer"] = viewer
    saved[f"debug symbols: {len(libraries) - len(kept)} libraries"] = stripped
    after = size([venv])
    for what, n in saved.items():
        say(f"slim: {n / 1e6:7.1f} MB  {what}")
    say(f"slim: {venv} from {before / 1e6:.0f} MB to {after / 1e6:.0f} MB; {len(kept)} libraries not stripped "
          f"(they do not load stripped, or alone): {', '.join(p.name for p in kept[:12])}"
          + (" ..." if len(kept) > 12 else ""))


if __name__ == "__main__":
    main(Path(sys.argv[1]))

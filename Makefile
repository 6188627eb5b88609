# pm1r: `make run` and `make test` work on a fresh machine with Python 3.11 (the lock files': docs/testing.md).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test

.PHONY: run test check chromium cc docs bench load load-console load-viewers reproduce reproduce-docs clean lock

# the exact versions, with their hashes, that every install takes (docs/testing.md: "Installs that can be
# repeated"); pyproject.toml keeps the ranges the code supports, `make lock` resolves them again
RUN_LOCK   := requirements/run.txt
TEST_LOCK  := requirements/test.txt
BENCH_LOCK := requirements/bench.txt

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip

# `make run` installs what the server needs, no more; the test tools (Playwright, mypy, schemathesis, MkDocs...)
# come with the first `make test`, `make check` or `make docs`
$(STAMP): pyproject.toml $(RUN_LOCK) | $(BIN)/python
	$(BIN)/python -m pip install --require-hashes -r $(RUN_LOCK)
	$(BIN)/python -m pip install --no-deps -e .
	touch $(STAMP)

$(TEST_STAMP): $(STAMP) $(TEST_LOCK)
	$(BIN)/python -m pip install --require-hashes -r $(TEST_LOCK)
	touch $(TEST_STAMP)

# the lock files resolved again from pyproject.toml, for CPython 3.11 on Linux x86_64 (the versions already locked
# are kept where they still fit; `make lock UPGRADE=1` takes the newest); then `make test`
UV_VERSION := 0.13.15
LOCK_FLAGS  = --generate-hashes --python-version 3.11 --python-platform x86_64-manylinux_2_28 \
  --custom-compile-command 'make lock' --quiet $(if $(UPGRADE),--upgrade)
lock: | $(BIN)/python
	$(BIN)/python -m pip install --quiet uv==$(UV_VERSION)
	$(BIN)/uv pip compile pyproject.toml $(LOCK_FLAGS) -o $(RUN_LOCK)
	$(BIN)/uv pip compile pyproject.toml --extra test -c $(RUN_LOCK) $(LOCK_FLAGS) -o $(TEST_LOCK)
	$(BIN)/uv pip compile pyproject.toml --extra bench -c $(TEST_LOCK) $(LOCK_FLAGS) -o $(BENCH_LOCK)

# the kernels compiled (or loaded from numba's cache) right after installing, so that no first run waits for them
.PHONY: warmup
warmup: $(STAMP)
	@$(BIN)/pm1r warmup

# the dashboard's third-party code (uPlot) comes from npm, pinned by web/package-lock.json
WEB_STAMP := web/node_modules/.installed
$(WEB_STAMP): web/package.json web/package-lock.json
	@command -v npm >/dev/null || { echo "npm is needed for the dashboard (Node.js 18+): install nodejs and npm"; exit 1; }
	cd web && npm ci --no-audit --no-fund
	touch $(WEB_STAMP)

run: $(STAMP) $(WEB_STAMP) warmup
	$(BIN)/pm1r serve --data-dir data

# the browser tests drive Debian's Chromium (Playwright's own browser download does not work offline)
chromium:
	@command -v chromium >/dev/null || { \
	  [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null || { \
	    echo "the browser tests need Debian's chromium: sudo apt-get install chromium"; exit 1; }; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; }

# the C export's tests compile the exported controllers with the system's cc (docs/export.md)
cc:
	@command -v cc >/dev/null || { \
	  [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null || { \
	    echo "the C export's tests need a C compiler: sudo apt-get install gcc"; exit 1; }; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq gcc libc6-dev >/dev/null; }

# (no resident warm process: the suite starts and stops the ones it tests, and CI leaves nothing behind)
# `make test TEST_PROCESSES=N`: in N pytest-xdist processes, each file in one of them (a module's server is started
# once); one by default, as two were no faster on 2 cores (docs/testing.md: "Duration")
TEST_PROCESSES ?= 1
test: export PM1R_RESIDENT := 0
test: $(TEST_STAMP) $(WEB_STAMP) chromium cc warmup
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest $(if $(filter-out 1,$(TEST_PROCESSES)),-n $(TEST_PROCESSES) --dist loadfile)

# day to day: lint, types and the fast unit tests (the core's, the CLI's in-process ones, the import graph); no
# browser, no server process, no cold compile (docs/testing.md: under a minute on a warm machine)
CHECK_TESTS := tests/sim_core tests/test_imports.py \
  --deselect tests/sim_core/test_compile.py::test_each_kernel_is_compiled_once_and_only_when_it_is_used
check: $(TEST_STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q $(CHECK_TESTS)

# the documentation site (MkDocs + Material, mkdocs.yml) into build/docs; --strict: a broken link is an error
docs: $(TEST_STAMP)
	$(BIN)/mkdocs build --strict --site-dir build/docs

bench: $(STAMP)
	$(BIN)/python -m pip install --require-hashes -r $(BENCH_LOCK)
	$(BIN)/python benchmarks/bench_compile.py
	$(BIN)/python benchmarks/bench_engine.py
	$(BIN)/python benchmarks/bench_sweep.py

# the server under load: max_live_runs live runs, WebSocket clients, REST calls, a stalled client; in solo mode,
# then in class mode (a teacher, a class, a token per student), side by side (about three minutes)
load: $(STAMP)
	$(BIN)/python -m pip install --require-hashes -r $(BENCH_LOCK)
	$(BIN)/python benchmarks/bench_load.py

# the same in class mode with the teacher's console watching the class in the second window (about two minutes)
load-console: $(STAMP)
	$(BIN)/python -m pip install --require-hashes -r $(BENCH_LOCK)
	$(BIN)/python benchmarks/bench_load.py --mode class --second console

# the same with every student opening their live run in the Rerun viewer served from /rerun/ (pm1r serve --rerun)
load-viewers: $(STAMP)
	$(BIN)/python -m pip install --require-hashes -r $(BENCH_LOCK)
	$(BIN)/python benchmarks/bench_load.py --mode class --second viewers

# report.md, the paper's figures, JSON, CSV and recordings; reproduce-docs refreshes the committed report and figures
reproduce: $(STAMP)
	$(BIN)/pm1r reproduce --out data/reproduce

reproduce-docs: $(STAMP)
	$(BIN)/pm1r reproduce --report-only --best --out docs/reproduce

# the image built and used for real by a Docker engine (docs/docker.md); not part of `make test`
.PHONY: docker-check
docker-check:
	$(PYTHON) docker/check.py --pm1r $(BIN)/pm1r

clean:
	rm -rf $(VENV) web/node_modules build *.egg-info .mypy_cache .pytest_cache .ruff_cache

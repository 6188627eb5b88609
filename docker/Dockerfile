# pm1r: the server and its dashboard in one image.
#   docker build -f docker/Dockerfile -t pm1r .        (the context is the repository's top level)
#   docker run -p 127.0.0.1:8000:8000 -v pm1r-data:/data pm1r
# The same image runs a Dask scheduler or worker (`dask scheduler`, `dask worker ...`): see docker/compose.yml.

# --- the dashboard's third-party code (uPlot), pinned by web/package-lock.json
FROM node:20-slim AS web
WORKDIR /src/web
COPY web/package.json web/package-lock.json ./
# (--omit=dev: axe-core, a devDependency, is for the browser tests)
RUN npm ci --omit=dev --no-audit --no-fund

# --- the package in a virtual environment
FROM python:3.11-slim AS build
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1
# binutils for strip (docker/slim.py); the slim image has none
RUN apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends binutils \
    && rm -rf /var/lib/apt/lists/*
RUN python -m venv /opt/pm1r
WORKDIR /src
# the dependencies in a layer of their own, from the lock alone (the versions and hashes `make run` installs), so
# that a change to the code or the README installs the package again but not its dependencies
COPY requirements/run.txt requirements/
RUN /opt/pm1r/bin/python -m pip install --require-hashes -r requirements/run.txt
COPY pyproject.toml README.md ./
COPY sim_core/ sim_core/
COPY server/ server/
RUN /opt/pm1r/bin/python -m pip install --no-deps .
# what the runtime does not need (debug symbols, installers, headers, test suites): docs/docker.md
COPY docker/slim.py docker/
RUN /opt/pm1r/bin/python docker/slim.py /opt/pm1r

# --- the runtime: the virtual environment, the dashboard's files, a non-root user, the data volume
FROM python:3.11-slim AS runtime
COPY --from=build /opt/pm1r /opt/pm1r
COPY web/ /opt/pm1r-web/
COPY --from=web /src/web/node_modules/ /opt/pm1r-web/node_modules/
ENV PATH=/opt/pm1r/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/opt/pm1r-numba \
    PM1R_WEB_DIR=/opt/pm1r-web \
    PM1R_DATA_DIR=/data \
    PM1R_HOST=0.0.0.0 \
    PM1R_PORT=8000
# the compiled kernels (single and live runs, batches and sweeps), built once here so that workers start
# without compiling; the cache stays writable for the user, whose CPU may want kernels of its own
RUN useradd --system --uid 10001 --user-group --create-home --home-dir /home/pm1r pm1r \
    && mkdir -p /data "$NUMBA_CACHE_DIR" \
    && python -c "import sim_core; sim_core.warm_up()" \
    && chown -R pm1r:pm1r /data "$NUMBA_CACHE_DIR"
USER pm1r
WORKDIR /home/pm1r
VOLUME ["/data"]
EXPOSE 8000
# asked every 10 s, so healthy about 10 s after the start (--start-interval needs Docker 25; 20.10 refuses it)
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import os, sys, urllib.request; port = os.environ.get('PM1R_PORT', '8000'); sys.exit(urllib.request.urlopen(f'http://127.0.0.1:{port}/api/health', timeout=4).status != 200)"]
CMD ["pm1r", "serve"]

# pm1r in containers: the server and dashboard, its runs in a named volume.
#   docker compose -f docker/compose.yml up                  # http://127.0.0.1:8000
#   docker compose -f docker/compose.yml --profile dask up   # plus a Dask scheduler and two workers for sweeps
# Only the server's port is published, on the host's loopback unless told otherwise; for a class on the network:
#   PM1R_TEACHER_TOKEN=<the teacher's token> PM1R_PUBLISH=0.0.0.0 docker compose -f docker/compose.yml up
# (docs/classroom.md). The Dask scheduler and workers are on an internal network of their own with the server:
# nothing outside the compose project reaches them, and the scheduler serves no dashboard.

x-image: &image
  image: pm1r:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  init: true

services:
  pm1r:
    <<: *image
    # with the dask profile the scheduler is on the dask network: the sweep backend then uses it
    command:
      - sh
      - -c
      - >-
        if getent hosts scheduler >/dev/null; then export PM1R_DASK_ADDRESS=tcp://scheduler:8786; fi;
        exec pm1r serve
    environment:
      # the teacher's Bearer token (empty or unset: the server makes one at its first start and prints the
      # teacher's link in its log; it listens beyond the container's loopback, so it is always in class mode)
      PM1R_TEACHER_TOKEN: ${PM1R_TEACHER_TOKEN:-}
    ports:
      - "${PM1R_PUBLISH:-127.0.0.1}:${PM1R_HOST_PORT:-8000}:8000"
    networks: [default, dask]
    volumes:
      - pm1r-data:/data
    depends_on:
      scheduler:
        condition: service_healthy
        required: false
    stop_grace_period: 30s
    restart: unless-stopped

  scheduler:
    <<: *image
    profiles: [dask]
    # no dashboard (a Bokeh page that shows and controls the cluster, without authentication); the
    # scheduler's port is on the internal network only, never published
    command: ["dask", "scheduler", "--no-dashboard"]
    networks: [dask]
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8786), timeout=4).close()"]
      interval: 10s
      timeout: 5s
      start_period: 20s
      retries: 3

  worker:
    <<: *image
    profiles: [dask]
    command: ["dask", "worker", "tcp://scheduler:8786", "--no-dashboard"]
    networks: [dask]
    deploy:
      replicas: 2
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      disable: true

networks:
  default: {}
  # the scheduler's protocol has no authentication and no TLS: its network reaches nothing outside the
  # project (internal: no route out, no port published), the server and the workers only
  dask:
    internal: true

volumes:
  pm1r-data:

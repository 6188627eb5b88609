# pm1r in containers: the server and dashboard, its runs in a named volume.
#   docker compose -f docker/compose.yml up                  # http://127.0.0.1:8000
#   docker compose -f docker/compose.yml --profile dask up   # plus a Dask scheduler and two workers for sweeps
# The port is published on the host's loopback only; to share it on the network, give a token and an address:
#   PM1R_API_TOKEN=s3cret PM1R_PUBLISH=0.0.0.0 docker compose -f docker/compose.yml up

x-image: &image
  image: pm1r:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  init: true

services:
  pm1r:
    <<: *image
    # with the dask profile the scheduler is in the project's network: the sweep backend then uses it
    command:
      - sh
      - -c
      - >-
        if getent hosts scheduler >/dev/null; then export PM1R_DASK_ADDRESS=tcp://scheduler:8786; fi;
        exec pm1r serve
    environment:
      PM1R_API_TOKEN: ${PM1R_API_TOKEN:-}
    ports:
      - "${PM1R_PUBLISH:-127.0.0.1}:${PM1R_HOST_PORT:-8000}:8000"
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
    command: ["dask", "scheduler"]
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8786), timeout=4).close()"]
      interval: 10s
      timeout: 5s
      start_period: 20s
      retries: 3

  worker:
    <<: *image
    profiles: [dask]
    command: ["dask", "worker", "tcp://scheduler:8786"]
    deploy:
      replicas: 2
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      disable: true

volumes:
  pm1r-data:

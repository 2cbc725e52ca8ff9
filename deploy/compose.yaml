# portrait3d scaled out on one Docker host: PostgreSQL 15 as the shared job store and queue, one
# API replica (`serve --workers 0`) and two worker processes (`worker`). All job data (records,
# queue, events, input and result files) lives in PostgreSQL, so API and workers share no volume;
# the only named volume is the database's.
#
#   docker compose -f deploy/compose.yaml up --build      # builds portrait3d:latest from ../Dockerfile
#   curl -s http://127.0.0.1:8080/readyz
#
# The database password: PORTRAIT3D_DB_PASSWORD from the environment or from deploy/.env (Compose
# reads the .env file beside this file; keep it out of git), e.g. a line
#   PORTRAIT3D_DB_PASSWORD=<output of: openssl rand -hex 24>
# It goes into a postgresql:// URL unescaped, so use URL-safe characters (hex is). Without it the
# default below is used: "not-a-real-password-change-me", fit for a local try-out only.
#
# On the project's machines deploy/container_test.sh runs it with podman-compose 1.0.3 and the
# override compose.host-network.yaml (every service on the host's network, as tests may only use
# loopback there): a job on a worker, and a worker killed mid-job whose job completes.
# tests/node/deploy_manifests_check.mjs checks it statically against the Dockerfile and the
# program's flags (ctest -R deploy_manifests).
name: portrait3d

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: portrait3d
      POSTGRES_DB: portrait3d
      POSTGRES_PASSWORD: ${PORTRAIT3D_DB_PASSWORD:-not-a-real-password-change-me}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "portrait3d", "-d", "portrait3d"]
      interval: 5s
      timeout: 5s
      retries: 12
      start_period: 10s
    restart: unless-stopped

  # API-only replica: accepts, lists and streams jobs, runs none, and loads no models (the
  # one-process server idles at ~250 MiB resident with them loaded: an upper bound here). The
  # limit leaves room for uploads (up to --max-upload-bytes, default 16 MiB, each) and downloads.
  api:
    image: portrait3d:latest
    build:
      context: ..
      dockerfile: Dockerfile
    command: ["serve", "--workers", "0"]
    environment:
      PORTRAIT3D_STORE: postgresql://portrait3d:${PORTRAIT3D_DB_PASSWORD:-not-a-real-password-change-me}@postgres:5432/portrait3d
    ports:
      # Loopback only: the API has no keys until PORTRAIT3D_API_KEYS is set.
      - "127.0.0.1:8080:8080"
    depends_on:
      postgres:
        condition: service_healthy
    # The image's HEALTHCHECK probes /healthz (alive); Compose's "healthy" here means ready.
    # CMD-SHELL, not CMD: podman-compose 1.0.3 joins a CMD list into one `sh -c` script, which
    # then ran bash's /dev/tcp redirection in sh and always failed.
    healthcheck:
      test: ["CMD-SHELL", "bash -c \"exec 3<>/dev/tcp/127.0.0.1/8080 && printf 'GET /readyz HTTP/1.0\\r\\n\\r\\n' >&3 && head -n 1 <&3 | grep -q ' 200 '\""]
      interval: 15s
      timeout: 5s
      retries: 3
      start_period: 120s
    # The image's PORTRAIT3D_SHUTDOWN_GRACE (8s) plus time to exit.
    stop_grace_period: 15s
    deploy:
      resources:
        reservations:
          memory: 256M
        limits:
          memory: 1G
    restart: unless-stopped

  # Workers: each runs one job at a time on 2 compute threads. A default-preset job peaks at
  # ~720 MiB resident and keeps 2 cores busy for ~14 s (fast: 510 MiB, ~10 s; README's preset
  # table, from `portrait3d bench`); the 2G limit also covers a `high` job (1.52 GiB). Jobs and
  # threads are set explicitly: the defaults are sized from the cores the process may run on,
  # which in a container are the host's, not its CPU limit.
  worker:
    image: portrait3d:latest
    build:
      context: ..
      dockerfile: Dockerfile
    command: ["worker"]
    environment:
      PORTRAIT3D_STORE: postgresql://portrait3d:${PORTRAIT3D_DB_PASSWORD:-not-a-real-password-change-me}@postgres:5432/portrait3d
      PORTRAIT3D_WORKERS: "1"
      PORTRAIT3D_WORKER_THREADS: "2"
      # /healthz, /readyz and /metrics of the worker, reachable from other containers.
      PORTRAIT3D_HEALTH_HOST: 0.0.0.0
      PORTRAIT3D_HEALTH_PORT: "8081"
      # A running job gets this long to finish on `docker compose stop` before it is requeued
      # (a default job takes ~14 s, high about 3 min); stop_grace_period leaves time to requeue
      # and exit.
      PORTRAIT3D_SHUTDOWN_GRACE: 60s
    expose:
      - "8081"
    depends_on:
      postgres:
        condition: service_healthy
    # Probes readiness (the image's HEALTHCHECK only liveness) on the worker's health port, as
    # its environment sets it (an override may move it; 8081 when unset, the image's default).
    # CMD-SHELL as the API's.
    healthcheck:
      test: ["CMD-SHELL", "bash -c \"exec 3<>/dev/tcp/127.0.0.1/$${PORTRAIT3D_HEALTH_PORT:-8081} && printf 'GET /readyz HTTP/1.0\\r\\n\\r\\n' >&3 && head -n 1 <&3 | grep -q ' 200 '\""]
      interval: 15s
      timeout: 5s
      retries: 3
      start_period: 120s
    stop_grace_period: 75s
    deploy:
      replicas: 2
      resources:
        reservations:
          memory: 1G
        limits:
          cpus: "2"
          memory: 2G
    restart: unless-stopped

volumes:
  pgdata:

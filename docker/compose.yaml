# quadflight with Docker Compose (or Podman Compose).
#
#     docker compose -f docker/compose.yaml up -d --build
#     docker compose -f docker/compose.yaml logs -f
#     docker compose -f docker/compose.yaml down        # keeps the data volume
#
# Upgrade: pull or rebuild the image and `up -d` again; the new container opens
# the same volume and applies pending schema migrations at start.
#
# The `scale` profile runs several replicas instead, sharing PostgreSQL (runs and
# the job queue) and NATS (live telemetry), behind nginx on port 8090:
#
#     docker compose -f docker/compose.yaml --profile scale up -d --build
#     docker compose -f docker/compose.yaml --profile scale up -d --scale replica=4
#
# See docker/DEPLOYMENT.md, "Several replicas".

name: quadflight

services:
  quadflight:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: quadflight:latest
    ports:
      # host:container. To keep it off the network, publish on loopback only:
      # "127.0.0.1:8080:8080".
      - "8080:8080"
    volumes:
      - quadflight-data:/data
    # Every setting with its default. The values are written out literally
    # rather than as ${VAR:-default}, so that QUADFLIGHT_* variables exported in
    # the shell that runs `docker compose` (a developer's local settings) do not
    # leak into the container.
    environment:
      # Listen address inside the container (the binary's own default is
      # 127.0.0.1:8080, unreachable through a published port).
      QUADFLIGHT_ADDR: "0.0.0.0:8080"
      # Run store on the volume. sqlite::memory: keeps nothing across restarts.
      QUADFLIGHT_DATABASE_URL: "sqlite:///data/quadflight.db"
      # Simulations that run at once. Unset = one per CPU core; an empty value
      # is an error, so the line stays commented out unless you set a number.
      # QUADFLIGHT_WORKERS: "2"
      # Accepted flights that may wait for a worker; beyond it POST answers 503.
      QUADFLIGHT_QUEUE_CAPACITY: "256"
      # text | json
      QUADFLIGHT_LOG_FORMAT: "text"
      # Seconds running flights get after SIGTERM; keep it below
      # stop_grace_period (10 s) so the drain ends before Docker sends SIGKILL.
      QUADFLIGHT_SHUTDOWN_GRACE_S: "7"
      # Request limits.
      QUADFLIGHT_MAX_WAYPOINTS: "10000"
      QUADFLIGHT_MAX_SIM_TIME_S: "600"
      QUADFLIGHT_BODY_LIMIT_BYTES: "2097152"
      # Comma-separated allowed origins, e.g. "https://ops.example.com";
      # empty turns CORS off.
      QUADFLIGHT_CORS_ORIGINS: ""
      # Log filter (tracing EnvFilter syntax); this is the built-in default.
      # An empty value would silence everything below ERROR.
      RUST_LOG: "info,tower_http=info,sqlx=warn"
      # Where `quadflight healthcheck` looks; change it with the port in
      # QUADFLIGHT_ADDR.
      QUADFLIGHT_HEALTHCHECK_URL: "http://127.0.0.1:8080"
      # Plain text logs without ANSI colours (as in the image).
      NO_COLOR: "1"
    healthcheck:
      test: ["CMD", "/usr/local/bin/quadflight", "healthcheck"]
      interval: 15s
      timeout: 5s
      start_period: 10s
      retries: 3
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 10s
    # Hardening: the service writes only to /data (and SQLite's temporary
    # files to /tmp), binds an unprivileged port and needs no capabilities.
    read_only: true
    tmpfs:
      - /tmp
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true

  # ---- the scale profile ---------------------------------------------------

  postgres:
    profiles: ["scale"]
    image: docker.io/library/postgres:15
    environment:
      POSTGRES_USER: "quadflight"
      POSTGRES_PASSWORD: "quadflight"
      POSTGRES_DB: "quadflight"
    volumes:
      - quadflight-postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "quadflight", "-d", "quadflight"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  nats:
    profiles: ["scale"]
    image: docker.io/library/nats:2.10-alpine
    # JetStream is not needed (live streams are plain subjects); -m serves /healthz
    command: ["-m", "8222"]
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8222/healthz"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  replica:
    profiles: ["scale"]
    image: quadflight:latest
    build:
      context: ..
      dockerfile: docker/Dockerfile
    # two by default; `--scale replica=N` for more. The replica id defaults to the
    # container's host name and the process id, unique per container.
    deploy:
      replicas: 2
    depends_on:
      postgres:
        condition: service_healthy
      nats:
        condition: service_healthy
    environment:
      QUADFLIGHT_ADDR: "0.0.0.0:8080"
      QUADFLIGHT_DATABASE_URL: "postgres://quadflight:quadflight@postgres:5432/quadflight"
      QUADFLIGHT_NATS_URL: "nats://nats:4222"
      # A killed replica's flights go back to the queue this long after it stopped.
      QUADFLIGHT_LEASE_MS: "10000"
      QUADFLIGHT_QUEUE_POLL_MS: "1000"
      # With a shared queue the cap holds the whole queue, not one replica's.
      QUADFLIGHT_QUEUE_CAPACITY: "10000"
      QUADFLIGHT_LOG_FORMAT: "json"
      QUADFLIGHT_SHUTDOWN_GRACE_S: "7"
      QUADFLIGHT_HEALTHCHECK_URL: "http://127.0.0.1:8080"
      RUST_LOG: "info,tower_http=info,sqlx=warn"
      NO_COLOR: "1"
    healthcheck:
      test: ["CMD", "/usr/local/bin/quadflight", "healthcheck"]
      interval: 15s
      timeout: 5s
      start_period: 10s
      retries: 3
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 15s
    read_only: true
    tmpfs:
      - /tmp
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true

  lb:
    profiles: ["scale"]
    image: docker.io/library/nginx:1.27-alpine
    depends_on:
      replica:
        condition: service_healthy
    ports:
      - "8090:8090"
    volumes:
      - ./nginx.conf:/etc/nginx/conf.d/default.conf:ro
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8090/readyz"]
      interval: 15s
      timeout: 5s
      retries: 3
    restart: unless-stopped

volumes:
  quadflight-data:
  quadflight-postgres:

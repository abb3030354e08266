# demcal as a fleet: PostgreSQL, the API server (no local simulations) and two workers.
#
#   docker compose build
#   docker compose up -d postgres
#   docker compose run --rm server token create --role admin   # the server binds 0.0.0.0: a token is required
#   docker compose up -d
#   docker compose up -d --scale worker=4                        # more workers on this host
#
# Caveat: written and checked against the commands it runs, but never started here — this machine
# has no container registry, so neither postgres:15-bookworm nor the Dockerfile's base images can
# be pulled (README, "Container image", for the local stand-ins the Dockerfile was built on).
name: demcal

x-demcal-env: &demcal-env
  DEMCAL_DB: postgres://demcal:demcal@postgres:5432/demcal
  RUST_LOG: info,sqlx=warn

services:
  postgres:
    image: postgres:15-bookworm
    environment:
      POSTGRES_USER: demcal
      POSTGRES_PASSWORD: demcal
      POSTGRES_DB: demcal
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "demcal", "-d", "demcal"]
      interval: 5s
      timeout: 3s
      retries: 20

  server:
    build: .
    image: demcal
    command: ["serve", "--no-local-workers", "--json-logs"]
    environment:
      <<: *demcal-env
      DEMCAL_BIND: 0.0.0.0:8080
    ports:
      - "8080:8080"
    depends_on:
      postgres:
        condition: service_healthy
    restart: unless-stopped

  worker:
    image: demcal
    command: ["worker", "--threads", "2", "--json-logs"]
    environment: *demcal-env
    deploy:
      replicas: 2
    depends_on:
      postgres:
        condition: service_healthy
      server:
        condition: service_started
    # The image's HEALTHCHECK asks the HTTP server, which a worker does not run.
    healthcheck:
      disable: true
    restart: unless-stopped
    # A worker stopped with SIGTERM hands its running job back to the queue at once.
    stop_grace_period: 30s

volumes:
  pgdata:

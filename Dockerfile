# syntax=docker/dockerfile:1
# demcal job server. Build:  docker build -t demcal .
#   (podman/buildah: podman build --format docker -t demcal .  — the default OCI format drops
#   HEALTHCHECK.)
# Run:    docker run --rm -p 8080:8080 -v demcal-data:/var/lib/demcal demcal
# The server binds 0.0.0.0 inside the container, which it refuses without an API token; create
# one first (it is stored, hashed, in the volume's database):
#   docker run --rm -v demcal-data:/var/lib/demcal demcal token create --role admin
# or start with DEMCAL_ALLOW_UNAUTHENTICATED_REMOTE=1 on a trusted network only.
# It runs as uid/gid 10001: a named volume gets that ownership from the image; a bind-mounted host
# directory must be writable by 10001 (else "unable to open database file").
# scripts/docker_smoke.sh IMAGE ENGINE checks all of this against a built image.

# ---- build stage -------------------------------------------------------------------------------
FROM rust:1-bookworm AS build
WORKDIR /src
# Dependencies first, so that source edits do not rebuild them.
COPY Cargo.toml Cargo.lock ./
RUN mkdir -p src benches \
    && echo 'fn main() {}' > src/main.rs \
    && echo '' > src/lib.rs \
    && echo 'fn main() {}' > benches/engine.rs \
    && cargo build --release --locked --bin demcal \
    && rm -rf src benches
COPY build.rs ./
COPY src ./src
COPY benches ./benches
COPY migrations ./migrations
COPY configs ./configs
COPY api ./api
# Touch the sources so cargo rebuilds the crate over the placeholder.
RUN touch src/main.rs src/lib.rs && cargo build --release --locked --bin demcal \
    && strip target/release/demcal

# ---- runtime stage -----------------------------------------------------------------------------
FROM debian:bookworm-slim AS runtime
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates curl \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 demcal \
    && useradd --system --uid 10001 --gid demcal --home-dir /var/lib/demcal --shell /usr/sbin/nologin demcal \
    && mkdir -p /var/lib/demcal /opt/demcal \
    && chown demcal:demcal /var/lib/demcal
COPY --from=build /src/target/release/demcal /usr/local/bin/demcal
# Campaign configs and the API description, e.g.
#   docker run --rm --entrypoint cat demcal /opt/demcal/configs/campaign_demo.toml | curl … --data-binary @-
COPY --from=build /src/configs /opt/demcal/configs
COPY --from=build /src/api /opt/demcal/api
USER demcal:demcal
WORKDIR /var/lib/demcal
# The SQLite database (WAL mode: demcal.db, demcal.db-wal, demcal.db-shm) lives on this volume.
VOLUME ["/var/lib/demcal"]
ENV DEMCAL_BIND=0.0.0.0:8080 \
    DEMCAL_DB=/var/lib/demcal/demcal.db \
    RUST_LOG=info,sqlx=warn
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/health || exit 1
ENTRYPOINT ["demcal"]
CMD ["serve", "--json-logs"]

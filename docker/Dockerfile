# quadflight container image.
#
# Build from the repository root (the context must be the root; .dockerignore
# there keeps target/, .git and local databases out of it):
#
#     docker build -f docker/Dockerfile -t quadflight .
#
# Run:
#
#     docker run -d --name quadflight -p 8080:8080 -v quadflight-data:/data quadflight
#
# .ci/smoke.sh reads the ENV, WORKDIR, USER, VOLUME, EXPOSE, HEALTHCHECK,
# ENTRYPOINT and CMD lines of the last stage below and runs the release binary
# exactly that way on the host, so a change here is exercised there too.

############################################################################
# Builder: compiles the release binary.
############################################################################
FROM docker.io/library/rust:1.95-slim-bookworm AS builder

# The Cargo profile keeps line tables (debug = "line-tables-only"), which
# triple the binary's size. The image drops the DWARF data but keeps the symbol
# table, so a panic backtrace (RUST_BACKTRACE=1) still names the functions.
# Set in ENV so that both cargo runs below use the same profile and the
# dependency layer stays valid for the second one.
ENV CARGO_PROFILE_RELEASE_STRIP=debuginfo \
    CARGO_TERM_COLOR=never

WORKDIR /build

# Dependency caching: stub targets rather than cargo-chef.
# This layer is rebuilt only when Cargo.toml or Cargo.lock change. Cargo
# refuses a manifest whose declared targets are missing, so every target the
# manifest names gets an empty stand-in here: the library (src/lib.rs), the
# binary (src/main.rs) and the `[[bench]] name = "engine"` target
# (benches/engine.rs). Integration tests in tests/ are discovered, not
# declared, and `cargo build` does not build them, so they need no stub and
# are not copied. If Cargo.toml gains another explicitly declared target
# ([[bin]], [[bench]], [[example]], [[test]] with a path), add its stub here.
# cargo-chef would do this bookkeeping itself, but `cargo install cargo-chef`
# compiles a few hundred crates (minutes on a small builder, on every cold
# build) and is one more tool to pin; these three stubs cost nothing.
COPY Cargo.toml Cargo.lock ./
RUN mkdir -p src benches \
    && printf 'fn main() {}\n' > src/main.rs \
    && printf '\n' > src/lib.rs \
    && printf 'fn main() {}\n' > benches/engine.rs \
    && cargo build --release --locked \
    && rm -rf src benches

# The real sources. migrations/ (sqlx::migrate!) and static/ (the dashboard,
# include_str!) are embedded at compile time; benches/ only has to exist for the
# manifest. tests/dockerfile.rs checks that every file the crate embeds is copied. The stubs' build outputs are
# newer than the copied files' timestamps, so the entry points are touched to
# make cargo rebuild the crate itself (the dependencies stay cached); the
# stub binary prints nothing, so the --version check fails if it slipped through.
COPY src ./src
COPY build.rs ./
COPY migrations ./migrations
COPY static ./static
COPY benches ./benches
RUN touch src/main.rs src/lib.rs \
    && cargo build --release --locked \
    && test -n "$(./target/release/quadflight --version)"

############################################################################
# Runtime: Debian slim with the binary, no packages added. The binary needs
# only glibc, libm and libgcc_s (SQLite is compiled in, no OpenSSL, no
# outbound TLS, so no ca-certificates); the builder is bookworm too, so the
# glibc versions match.
############################################################################
FROM docker.io/library/debian:bookworm-slim AS runtime

ARG VERSION=0.1.0
ARG REVISION=unknown
ARG CREATED=unknown

LABEL org.opencontainers.image.title="quadflight" \
      org.opencontainers.image.description="Quadrotor trajectory planning and geometric-control flight simulation as an HTTP/WebSocket service" \
      org.opencontainers.image.licenses="MIT" \
      org.opencontainers.image.version="${VERSION}" \
      org.opencontainers.image.revision="${REVISION}" \
      org.opencontainers.image.created="${CREATED}" \
      org.opencontainers.image.base.name="docker.io/library/debian:bookworm-slim"

# A fixed, non-root UID/GID (10001) so that the owner of the /data volume is
# the same in every image version and a bind mount can be prepared with
# `chown 10001:10001`. --no-log-init keeps lastlog/faillog from growing.
RUN groupadd --gid 10001 quadflight \
    && useradd --no-log-init --uid 10001 --gid 10001 \
        --home-dir /data --no-create-home --shell /usr/sbin/nologin quadflight \
    && mkdir /data \
    && chown 10001:10001 /data \
    && chmod 0750 /data

# Owned by root and not writable by the service user.
COPY --from=builder /build/target/release/quadflight /usr/local/bin/quadflight

# Listen on every interface of the container (the binary's default is
# loopback only) and keep the run store on the volume. NO_COLOR keeps ANSI
# escapes out of the text logs that `docker logs` shows. Every other setting
# keeps the binary's default; see docker/DEPLOYMENT.md for the full list.
ENV QUADFLIGHT_ADDR=0.0.0.0:8080 \
    QUADFLIGHT_DATABASE_URL=sqlite:///data/quadflight.db \
    NO_COLOR=1

WORKDIR /data
# The run store (quadflight.db and its -wal/-shm files). A new named volume is
# initialised from this directory, so it starts out owned by 10001:10001.
VOLUME ["/data"]

USER 10001:10001

EXPOSE 8080

# The service drains on SIGTERM: it stops accepting, gives running flights
# QUADFLIGHT_SHUTDOWN_GRACE_S (default 7 s) to finish, leaves the rest to be
# re-queued at the next start, and exits 0, all within Docker's default 10 s
# stop timeout. The binary is PID 1 and handles SIGTERM/SIGINT itself.
STOPSIGNAL SIGTERM

# `quadflight healthcheck` GETs /healthz (default http://127.0.0.1:8080; set
# QUADFLIGHT_HEALTHCHECK_URL when QUADFLIGHT_ADDR uses another port), so the
# image needs no curl.
HEALTHCHECK --interval=15s --timeout=5s --start-period=10s --retries=3 \
    CMD ["/usr/local/bin/quadflight", "healthcheck"]

ENTRYPOINT ["/usr/local/bin/quadflight"]
CMD ["serve"]

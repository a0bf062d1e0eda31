#!/usr/bin/env bash
# Property-based fuzzing of the HTTP API against its committed OpenAPI document
# (api/openapi.json) with schemathesis.
#
# Installs the pinned schemathesis (.ci/requirements-schemathesis.txt) into a venv under
# target/ (ignored by git, reused between runs), builds the debug binary, serves it on a
# free loopback port with a temporary database, and runs every check on every operation
# with a fixed seed: examples, coverage (boundary values), fuzzing and stateful phases.
# Fails on any 5xx, any response the document does not allow, any schema-invalid request
# the server accepts, any schema-valid one it rejects for a reason the document could have
# stated (.ci/schemathesis_hooks.py, .ci/schemathesis.toml), and on a server that died or
# panicked. About 1-2 minutes on 2 cores.
#
# Usage: bash .ci/schemathesis.sh [extra `schemathesis run` options]
#   SCHEMATHESIS_SEED (default 42) and SCHEMATHESIS_MAX_EXAMPLES (default 30) override
#   the seed and the examples per operation, e.g. to search further by hand.
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=target/schemathesis-venv
REQS=.ci/requirements-schemathesis.txt
SEED=${SCHEMATHESIS_SEED:-42}
MAX_EXAMPLES=${SCHEMATHESIS_MAX_EXAMPLES:-30}
started=$SECONDS

say() { printf 'schemathesis.sh: %s\n' "$*"; }

# The venv: created once, reinstalled when the pinned requirements change.
stamp="$VENV/.requirements"
if [[ ! -x "$VENV/bin/schemathesis" ]] || ! cmp -s "$REQS" "$stamp"; then
    say "installing $(grep -v '^#' "$REQS" | tr '\n' ' ')into $VENV"
    rm -rf -- "$VENV"
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet --disable-pip-version-check -r "$REQS"
    cp "$REQS" "$stamp"
fi

say "building the binary"
cargo build --locked --quiet --bin quadflight

tmp=$(mktemp -d)
log="$tmp/server.log"
server_pid=""
cleanup() {
    if [[ -n "$server_pid" ]] && kill -0 "$server_pid" 2>/dev/null; then
        kill -TERM "$server_pid" 2>/dev/null || true
        for _ in $(seq 1 50); do
            kill -0 "$server_pid" 2>/dev/null || break
            sleep 0.2
        done
        kill -KILL "$server_pid" 2>/dev/null || true
        wait "$server_pid" 2>/dev/null || true
    fi
    rm -rf -- "$tmp"
}
trap cleanup EXIT

port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()')
base="http://127.0.0.1:${port}"
# One worker and no drain at the end: fuzzed flights may ask for long simulations, and
# the machine is shared with builds. A queue that cannot fill: its 503 queue_full is by
# design, and not what this run is after.
QUADFLIGHT_ADDR="127.0.0.1:${port}" \
    QUADFLIGHT_DATABASE_URL="sqlite://$tmp/fuzz.db" \
    QUADFLIGHT_WORKERS=1 \
    QUADFLIGHT_QUEUE_CAPACITY=100000 \
    QUADFLIGHT_SHUTDOWN_GRACE_S=0 \
    NO_COLOR=1 \
    target/debug/quadflight serve >"$log" 2>&1 &
server_pid=$!

up=""
for _ in $(seq 1 150); do
    if python3 -c 'import sys, urllib.request; urllib.request.urlopen(sys.argv[1], timeout=1)' \
        "$base/healthz" 2>/dev/null; then
        up=1
        break
    fi
    kill -0 "$server_pid" 2>/dev/null || break
    sleep 0.2
done
if [[ -z "$up" ]]; then
    say "the server did not answer $base/healthz; its log:"
    cat "$log"
    exit 1
fi
say "server up at $base (pid $server_pid); seed $SEED, $MAX_EXAMPLES examples per operation"

# The WebSocket endpoints are left out: schemathesis speaks plain HTTP only, so all it
# could send them is a request without an upgrade, answered 400 websocket_required, which
# it would count as a schema-valid request rejected. tests/http_api.rs (live) and
# tests/foxglove/ (foxglove) drive them with real WebSocket clients.
rc=0
"$VENV/bin/schemathesis" --config-file .ci/schemathesis.toml run api/openapi.json \
    --url "$base" \
    --checks all \
    --max-examples "$MAX_EXAMPLES" \
    --seed "$SEED" \
    --generation-database none \
    --no-color \
    --exclude-path '/v1/flights/{id}/live' \
    --exclude-path '/foxglove' \
    "$@" || rc=$?

if ! kill -0 "$server_pid" 2>/dev/null; then
    say "the server died during the run"
    rc=1
fi
if grep -q 'panicked' "$log"; then
    say "the server panicked during the run:"
    grep -n -A5 'panicked' "$log" | head -n 40
    rc=1
fi
if [[ $rc -ne 0 ]]; then
    say "last lines of the server log:"
    tail -n 40 "$log"
    say "FAILED after $((SECONDS - started)) s"
else
    say "passed in $((SECONDS - started)) s"
fi
exit "$rc"

#!/usr/bin/env bash
# The generated Python client, as a robotics user would make and use it: generate it
# with openapi-python-client from the committed api/openapi.json, then plan, fly, wait
# for and read the telemetry of one flight against a live server with an API token.
#
#   bash tests/python_client/run.sh
#
# Installs only what is missing: a venv with the pinned packages
# (target/python-client-venv), made again when requirements.txt changes.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
VENV="$ROOT/target/python-client-venv"
OUT="$ROOT/target/python-client"

if ! cmp -s "$HERE/requirements.txt" "$VENV/requirements.txt" 2>/dev/null \
  || ! "$VENV/bin/openapi-python-client" --version >/dev/null 2>&1; then
  echo "python_client/run.sh: creating $VENV" >&2
  rm -rf "$VENV"
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet --disable-pip-version-check -r "$HERE/requirements.txt"
  cp "$HERE/requirements.txt" "$VENV/requirements.txt"
fi

rm -rf "$OUT"
mkdir -p "$OUT"
# the generator must read the document without an error (warnings are printed)
(cd "$OUT" && PATH="$VENV/bin:$PATH" "$VENV/bin/openapi-python-client" generate \
  --path "$ROOT/api/openapi.json" --meta none --output-path "$OUT/quadflight_client")

cd "$ROOT"
cargo build --quiet --locked --release
DATA="$(mktemp -d)"
PORT="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
QUADFLIGHT_API_TOKEN=python-client-token \
  ./target/release/quadflight serve --addr "127.0.0.1:$PORT" \
  --database-url "sqlite://$DATA/runs.db" > "$DATA/server.log" 2>&1 &
SERVER=$!
trap 'kill "$SERVER" 2>/dev/null || true; rm -rf "$DATA"' EXIT
for _ in $(seq 100); do
  curl -sf "http://127.0.0.1:$PORT/healthz" >/dev/null && break
  sleep 0.1
done
PYTHONPATH="$OUT" QUADFLIGHT_URL="http://127.0.0.1:$PORT" QUADFLIGHT_TOKEN=python-client-token \
  "$VENV/bin/python" "$HERE/use_client.py"

#!/usr/bin/env bash
# Foxglove interoperability: the /foxglove endpoint against Foxglove's own protocol client
# (Node, @foxglove/ws-protocol on ws) and the MCAP export read back by the `mcap` package
# from PyPI (Python).
#
#   bash tests/foxglove/run.sh                        # starts a server on a free loopback port
#   QUADFLIGHT_URL=http://127.0.0.1:8080 bash tests/foxglove/run.sh   # uses a running one
#
# Installs only what is missing: the npm packages (npm ci, from the lock) and a venv with
# the pinned Python packages (target/foxglove-venv).
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
VENV="$ROOT/target/foxglove-venv"

if [ ! -f "$HERE/node_modules/@foxglove/ws-protocol/package.json" ]; then
  echo "foxglove/run.sh: npm ci" >&2
  (cd "$HERE" && npm ci --no-audit --no-fund)
fi
if ! "$VENV/bin/python" -c 'import mcap, zstandard' 2>/dev/null; then
  echo "foxglove/run.sh: creating $VENV" >&2
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet --disable-pip-version-check -r "$HERE/requirements.txt"
fi

# shellcheck source=../support/server.sh
source "$ROOT/tests/support/server.sh"
start_server "foxglove/run.sh"

cd "$HERE"
node --test --test-reporter=spec foxglove.test.mjs
"$VENV/bin/python" test_mcap.py

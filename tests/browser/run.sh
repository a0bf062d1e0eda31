#!/usr/bin/env bash
# Browser test of the dashboard: headless Chromium (Debian's) driven by playwright-core.
#
#   bash tests/browser/run.sh                        # starts a server on a free loopback port
#   QUADFLIGHT_URL=http://127.0.0.1:8080 bash tests/browser/run.sh   # uses a running one
#
# Installs only what is missing: Chromium (apt) and playwright-core (npm ci, from the lock).
# Screenshots go to tests/browser/artifacts/.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
CHROMIUM=/usr/bin/chromium

if [ ! -x "$CHROMIUM" ]; then
  echo "run.sh: installing chromium" >&2
  apt-get update
  DEBIAN_FRONTEND=noninteractive apt-get install -y chromium
fi
if [ ! -f "$HERE/node_modules/playwright-core/package.json" ]; then
  echo "run.sh: npm ci" >&2
  (cd "$HERE" && npm ci --no-audit --no-fund)
fi

# shellcheck source=../support/server.sh
source "$ROOT/tests/support/server.sh"
if [ -z "${QUADFLIGHT_URL:-}" ]; then
  # the server started here is a fresh release build: the outage test may run copies of it
  export QUADFLIGHT_BIN="${QUADFLIGHT_BIN:-${CARGO_TARGET_DIR:-$ROOT/target}/release/quadflight}"
fi
start_server "browser/run.sh"

cd "$HERE"
node --test --test-reporter=spec dashboard.test.mjs

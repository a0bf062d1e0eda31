# Sourced by the test scripts that need a running server (tests/browser/run.sh,
# tests/foxglove/run.sh). With QUADFLIGHT_URL set it uses that server; otherwise it
# starts a release build on a free loopback port with a temporary database, exports
# QUADFLIGHT_URL, and stops the server when the sourcing script exits.
#
#   source "$ROOT/tests/support/server.sh"; start_server NAME
SERVER_PID=""
SERVER_WORK=""

stop_server() {
  if [ -n "$SERVER_PID" ]; then
    # the server was started in its own process group: stop cargo and the binary together
    kill -TERM -- "-$SERVER_PID" 2>/dev/null || kill -TERM "$SERVER_PID" 2>/dev/null || true
    for _ in $(seq 1 50); do
      kill -0 "$SERVER_PID" 2>/dev/null || break
      sleep 0.2
    done
    kill -KILL -- "-$SERVER_PID" 2>/dev/null || true
    SERVER_PID=""
  fi
  if [ -n "$SERVER_WORK" ]; then rm -rf "$SERVER_WORK"; SERVER_WORK=""; fi
}

start_server() {
  local name="$1"
  if [ -n "${QUADFLIGHT_URL:-}" ]; then return 0; fi
  trap stop_server EXIT
  SERVER_WORK="$(mktemp -d)"
  local port
  port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
  echo "$name: starting the server on 127.0.0.1:$port (log: $SERVER_WORK/server.log)" >&2
  (cd "$ROOT" && exec setsid cargo run --release --quiet -- serve \
      --addr "127.0.0.1:$port" --database-url "sqlite://$SERVER_WORK/db") >"$SERVER_WORK/server.log" 2>&1 &
  SERVER_PID=$!
  export QUADFLIGHT_URL="http://127.0.0.1:$port"
  # a cold release build can take several minutes; give up after 20
  local deadline=$((SECONDS + 1200))
  until curl -sf "$QUADFLIGHT_URL/healthz" >/dev/null 2>&1; do
    if ! kill -0 "$SERVER_PID" 2>/dev/null; then
      echo "$name: the server exited before answering /healthz:" >&2
      tail -n 40 "$SERVER_WORK/server.log" >&2
      return 1
    fi
    if [ "$SECONDS" -ge "$deadline" ]; then
      echo "$name: no answer from $QUADFLIGHT_URL/healthz in time" >&2
      tail -n 40 "$SERVER_WORK/server.log" >&2
      return 1
    fi
    sleep 1
  done
  echo "$name: server up" >&2
}

#!/usr/bin/env bash
# The servers the tests talk to over real connections: PostgreSQL (the store's contract
# suite and the replica tests) and NATS (the replicas' live streams). The machine starts
# them before CI; this starts either again if it has stopped, and fails loudly if it
# cannot be reached.
set -euo pipefail

pg_up() { pg_isready -q -h 127.0.0.1 -p 5432 2>/dev/null; }

if ! pg_up; then
  echo "services.sh: PostgreSQL is not answering on 127.0.0.1:5432; starting it" >&2
  if [ -d /etc/postgresql ]; then
    pg_ctlcluster --skip-systemctl-redirect "$(ls /etc/postgresql | head -n 1)" main start || true
  fi
  for _ in $(seq 30); do pg_up && break; sleep 1; done
fi
if ! pg_up; then
  echo "services.sh: PostgreSQL is unreachable; the store's PostgreSQL tests cannot run" >&2
  exit 1
fi
psql -h 127.0.0.1 -U postgres -d test -qtAc 'select 1' >/dev/null
echo "services.sh: PostgreSQL ready"

# NATS (the replicas' live telemetry tests): the machine starts it with JetStream; this
# starts it again if it has stopped.
nats_up() { (exec 3<>/dev/tcp/127.0.0.1/4222) 2>/dev/null; }
if ! nats_up; then
  echo "services.sh: NATS is not answering on 127.0.0.1:4222; starting it" >&2
  if [ -x /usr/sbin/nats-server ]; then
    start-stop-daemon --start --oknodo --background --exec /usr/sbin/nats-server -- \
      -a 127.0.0.1 -p 4222 -js -sd /var/lib/nats-server -l /var/log/nats-server.log || true
  fi
  for _ in $(seq 30); do nats_up && break; sleep 1; done
fi
if ! nats_up; then
  echo "services.sh: NATS is unreachable on 127.0.0.1:4222; the replicas' live-stream tests cannot run" >&2
  exit 1
fi
echo "services.sh: NATS ready"

#!/usr/bin/env bash
# The session logs survive the database host (issue 26): a temporary primary
# (net/test/with_postgres.sh) and a synchronous streaming standby of it
# (pg_basebackup -R on loopback sockets), one csslam_server whose --wal names both
# (host=PRIMARY,STANDBY target_session_attrs=read-write), one device. Mid-run the primary
# is killed (pg_ctl stop -m immediate: as a crash) and the standby promoted (pg_ctl
# promote). Checked: the device answered every step and ended durable through its last
# step (every acknowledged step was committed on the standby before its ack: synchronous
# commit), the server reconnected its session's log to the promoted standby, and the
# promoted database holds the device's map and no session log after its goodbye.
#   scripts/standby_test.sh [OUT=out/standby]   (ctest: fleet_standby)
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${CSSLAM_PG_URI:-}" ]; then
  exec bash net/test/with_postgres.sh bash "$0" "$@"
fi
out=${1:-out/standby}
apps=${APPS:-build/apps}
rm -rf "$out"
mkdir -p "$out"
out=$(cd "$out" && pwd)
primary=$CSSLAM_PG_DIR
bin=$CSSLAM_PG_BIN
standby=$(mktemp -d /tmp/csslam_standby.XXXXXX)
chmod 755 "$standby"
as=()
if [ "$(id -u)" -eq 0 ]; then
  chown nobody "$standby"
  as=(runuser -u nobody --)
fi
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  (cd "$standby" && "${as[@]}" "$bin/pg_ctl" -D "$standby/data" -m immediate -w stop > /dev/null 2>&1) || true
  rm -rf "$standby"
}
trap cleanup EXIT
die() {
  echo "standby_test: FAIL: $*"
  for f in "$out"/*.err "$standby/postgres.log"; do [ -f "$f" ] && { echo "--- $f"; tail -n 15 "$f"; }; done
  exit 1
}
sql() {  # HOST SQL
  psql "postgresql:///postgres?host=$1&user=csslam" -At -c "$2"
}

# The standby: a base backup of the primary streaming from it, on a socket of its own.
(cd "$standby" && "${as[@]}" "$bin/pg_basebackup" -D "$standby/data" -h "$primary" -U csslam \
  -R -X stream > "$out/basebackup.log" 2>&1) || die "pg_basebackup: $(cat "$out/basebackup.log")"
(cd "$standby" && "${as[@]}" "$bin/pg_ctl" -D "$standby/data" -l "$standby/postgres.log" -w -t 60 \
  -o "-c listen_addresses='' -c unix_socket_directories='$standby' -c max_connections=200" \
  start > /dev/null) || die "the standby did not start"
# Synchronous: a commit returns once the standby has it.
sql "$primary" "ALTER SYSTEM SET synchronous_standby_names = '*'" > /dev/null
sql "$primary" "SELECT pg_reload_conf()" > /dev/null
for _ in $(seq 1 100); do
  [ "$(sql "$primary" "SELECT sync_state FROM pg_stat_replication" 2>/dev/null)" = sync ] && break
  sleep 0.1
done
[ "$(sql "$primary" "SELECT sync_state FROM pg_stat_replication")" = sync ] ||
  die "the standby is not a synchronous one"

wal="postgresql:///postgres?host=$primary,$standby&user=csslam&target_session_attrs=read-write"
"$apps/csslam_server" --listen=127.0.0.1:0 --wal="$wal" > "$out/server.out" 2> "$out/server.err" &
server=$!
pids+=("$server")
for _ in $(seq 1 300); do grep -q "listening on" "$out/server.out" 2>/dev/null && break; sleep 0.05; done
port=$(sed -n 's/.*listening on 127.0.0.1:\([0-9]*\).*/\1/p' "$out/server.out")
[ -n "$port" ] || die "the server did not listen"
"$apps/csslam_device" --server=127.0.0.1:$port --device_id=d1 --dataset=datasets/data/manhattan.g2o \
  --config=temporal+s+lc --max_steps=200 --realtime_factor=0.5 --connect_timeout_s=0.3 \
  --stream_timeout_s=5 --progress=false --output_json="$out/d1.json" --trajectory_dir="$out" \
  > "$out/d1.out" 2> "$out/d1.err" &
device=$!
pids+=("$device")
for _ in $(seq 1 600); do
  [ "$(sql "$primary" "SELECT count(*) FROM csslam_steps" 2>/dev/null || echo 0)" -ge 60 ] && break
  sleep 0.05
done
before=$(sql "$primary" "SELECT count(*) FROM csslam_steps")
# The primary's host dies; the standby is promoted.
(cd "$primary" && "${as[@]}" "$bin/pg_ctl" -D "$primary/data" -m immediate -w stop > /dev/null) ||
  die "cannot stop the primary"
(cd "$standby" && "${as[@]}" "$bin/pg_ctl" -D "$standby/data" -w promote > /dev/null) ||
  die "cannot promote the standby"
wait "$device" || die "the device exited with status $?"
kill -TERM "$server"
wait "$server" || die "the server exited with status $?"
python3 - "$out/d1.json" <<'EOF' || die "the device's run"
import json, sys
j = json.load(open(sys.argv[1]))
r, l = j["runs"][0], j["link"]
ok = (r["steps_answered"] == 200 and l["durable_through"] == 199 and not l["history_truncated"]
      and not l["refused"])
print(f"device: {r['steps_answered']} steps answered, durable through {l['durable_through']}, "
      f"{l['reconnects']} reconnects, error {r['translation_error_m']['mean']:.3f} m")
sys.exit(0 if ok else 1)
EOF
grep -q "reconnected (the connection was lost)" "$out/server.err" ||
  die "the session's log did not reconnect"
maps=$(sql "$standby" "SELECT count(*) FROM csslam_maps WHERE device_id = 'd1'")
logs=$(sql "$standby" "SELECT count(*) FROM csslam_sessions")
echo "primary killed with $before steps in csslam_steps; the promoted standby holds d1's map ($maps) and $logs session logs"
[ "$maps" = 1 ] && [ "$logs" = 0 ] || die "the promoted standby's tables"
echo "PASS standby"

#!/usr/bin/env bash
# Capacity (issue 26 item 4): how many devices one csslam_server holds at real time on
# M3500 (10 poses per step every 0.02 s, temporal+s+lc, W = 300), and how three servers
# behind HAProxy add up. For each server count in SERVERS and each N in COUNTS, N
# devices (ids c1..cN) replay M3500 from the start at real time (STEPS steps each, all
# at once), straight to the one server or through HAProxy (deploy/haproxy.cfg) to three;
# the session logs in PostgreSQL (--wal=postgresql://..., a temporary cluster).
# A device is held at real time when at its median step the newest summary it had
# applied was at most LAG_OK steps old (default 5: 0.1 s) and it took 95% of its steps
# within LATE_OK seconds of their time (default 0.1: it kept its own clock). One line per run:
#   servers devices held  lag median/p95 (steps)  late p95 (s)  cycle mean (s)
#   server cores (the servers' CPU seconds per device per second of its run)  error (m)
# All on this machine: with three servers on 2 cores the fleet figure measures the
# machine (the servers share its cores), not three machines.
#   scripts/fleet_capacity.sh [OUT=out/capacity]
# SERVERS (default "1 3"), COUNTS (default "1 2 4 8 12"), STEPS (default 200), APPS.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${CSSLAM_PG_URI:-}" ]; then
  exec bash net/test/with_postgres.sh bash "$0" "$@"
fi
out=${1:-out/capacity}
apps=${APPS:-build/apps}
counts=${COUNTS:-"1 2 4 8 12"}
server_counts=${SERVERS:-"1 3"}
steps=${STEPS:-200}
lag_ok=${LAG_OK:-5}
late_ok=${LATE_OK:-0.1}
data=datasets/data/manhattan.g2o
rm -rf "$out"
mkdir -p "$out"
out=$(cd "$out" && pwd)
pids=()
cleanup() { for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done; }
trap cleanup EXIT
free_port() {
  python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}
# The pseudo ground truth once, before any clock runs.
"$apps/csslam_device" --server=127.0.0.1:1 --connect_timeout_s=0.1 --dataset="$data" \
  --max_steps=1 --progress=false > /dev/null 2>&1 || true

printf "%-7s %-7s %-5s %-18s %-12s %-14s %-12s %s\n" servers devices held "lag med/p95 steps" \
  "late p95 s" "cycle mean s" "server cores" "error m"
for n_servers in $server_counts; do
  for n in $counts; do
    run="$out/s${n_servers}_d$n"
    mkdir -p "$run/traj"
    psql "$CSSLAM_PG_URI" -q -c "TRUNCATE csslam_sessions, csslam_steps, csslam_maps" \
      > /dev/null 2>&1 || true
    server_pids=()
    addresses=()
    for s in $(seq 1 "$n_servers"); do
      "$apps/csslam_server" --listen=127.0.0.1:0 --wal="$CSSLAM_PG_URI" \
        > "$run/server$s.out" 2> "$run/server$s.err" &
      server_pids+=("$!")
      pids+=("$!")
      for _ in $(seq 1 300); do grep -q "listening on" "$run/server$s.out" 2>/dev/null && break; sleep 0.05; done
      port=$(sed -n 's/.*listening on 127.0.0.1:\([0-9]*\).*/\1/p' "$run/server$s.out")
      [ -n "$port" ] || { echo "server $s did not listen"; cat "$run/server$s.err"; exit 1; }
      addresses+=("127.0.0.1:$port")
    done
    target=${addresses[0]}
    proxy_pid=
    if [ "$n_servers" -gt 1 ]; then
      [ "$n_servers" -eq 3 ] || { echo "SERVERS: 1 or 3 (deploy/haproxy.cfg names three)"; exit 2; }
      proxy_port=$(free_port)
      CSSLAM_LISTEN=127.0.0.1:$proxy_port CSSLAM_HEALTH=$(cd "$apps" && pwd)/csslam_health \
        CSSLAM_SERVER1=${addresses[0]} CSSLAM_SERVER2=${addresses[1]} CSSLAM_SERVER3=${addresses[2]} \
        haproxy -db -f deploy/haproxy.cfg > "$run/haproxy.out" 2> "$run/haproxy.err" &
      proxy_pid=$!
      pids+=("$proxy_pid")
      sleep 2.5  # two health checks: every server up
      target=127.0.0.1:$proxy_port
    fi
    device_pids=()
    for i in $(seq 1 "$n"); do
      "$apps/csslam_device" --server="$target" --device_id="c$i" --dataset="$data" \
        --config=temporal+s+lc --poses_per_step=10 --max_steps="$steps" --realtime_factor=1 \
        --progress=false --output_json="$run/c$i.json" --trajectory_dir="$run/traj" \
        > "$run/c$i.out" 2> "$run/c$i.err" &
      device_pids+=("$!")
      pids+=("$!")
    done
    for p in "${device_pids[@]}"; do wait "$p" || { echo "a device exited with status $?"; exit 1; }; done
    # The servers' CPU time (user + system, all threads) over the run, before they stop.
    cpu=0
    for p in "${server_pids[@]}"; do
      cpu=$(python3 -c "import os, sys; f = open('/proc/$p/stat').read().rsplit(')', 1)[1].split(); print($cpu + (int(f[11]) + int(f[12])) / os.sysconf('SC_CLK_TCK'))")
    done
    echo "$cpu" > "$run/server_cpu_s"
    for p in "${server_pids[@]}"; do kill -TERM "$p"; wait "$p" || true; done
    [ -n "$proxy_pid" ] && { kill -TERM "$proxy_pid"; wait "$proxy_pid" 2>/dev/null || true; }
    python3 - "$run" "$n_servers" "$n" "$lag_ok" "$late_ok" <<'EOF'
import csv, glob, json, re, statistics, sys
run, n_servers, n, lag_ok = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
late_ok = float(sys.argv[5])
period = 0.02
def pct(values, q):
    values = sorted(values)
    return values[min(len(values) - 1, int(q * len(values)))] if values else 0.0
held, lag_median, lag_p95, late_p95, errors = 0, [], [], [], []
for i in range(1, n + 1):
    rows = list(csv.DictReader(open(f"{run}/traj/c{i}_link.csv")))
    lags = [k - int(r["last_summary_step"]) for k, r in enumerate(rows)]
    late = [float(r["time_s"]) - k * period for k, r in enumerate(rows)]
    median, p95, late95 = statistics.median(lags), pct(lags, 0.95), pct(late, 0.95)
    lag_median.append(median)
    lag_p95.append(p95)
    late_p95.append(late95)
    errors.append(json.load(open(f"{run}/c{i}.json"))["runs"][0]["translation_error_m"]["mean"])
    held += median <= lag_ok and late95 <= late_ok
cycles = []
for f in glob.glob(f"{run}/server*.err"):
    cycles += [float(m) for m in re.findall(r"cycle time mean ([0-9.e-]+) s", open(f).read())]
# Server CPU per device per second of its run (the run: its steps at real time).
cpu = float(open(f"{run}/server_cpu_s").read()) / (n * len(rows) * period)
print(f"{n_servers:<7} {n:<7} {held:<5} {statistics.median(lag_median):>5.1f} / {max(lag_p95):<10.0f} "
      f"{max(late_p95):<12.3f} {statistics.mean(cycles) if cycles else 0:<14.3f} "
      f"{cpu:<12.2f} {statistics.median(errors):.3f} (median of {n})")
EOF
  done
done

#!/usr/bin/env bash
# The server's soak (issue 8): DEVICES devices on loopback against one csslam_server
# (write-ahead log on, fsync always) for about SECONDS seconds. Each device replays a
# synthetic Manhattan world of its own (seeded by its index); when one finishes it
# says goodbye (its map is exported, its session freed) and a new process of the same
# id starts another, so sessions come and go for the whole run. Sampled once a
# second: the server's resident memory and thread count. Reported: steps per second,
# per-cycle time (from the sessions' closing logs), memory over time, and lost steps
# (steps a device sent that its session did not hold when it closed, and histories
# truncated). Outputs in OUT (memory.csv, soak.png, the logs).
#   scripts/soak.sh [DEVICES=16] [SECONDS=300] [OUT=out/soak]
# PORT (default 50793), POSES (per dataset, default 1500), REALTIME (default 0.5),
# SEPARATORS (W, default 100).
set -euo pipefail
cd "$(dirname "$0")/.."
devices=${1:-16}
seconds=${2:-300}
out=${3:-out/soak}
apps=build/apps
port=${PORT:-50793}
poses=${POSES:-1500}
realtime=${REALTIME:-0.5}
separators=${SEPARATORS:-100}
rm -rf "$out"
mkdir -p "$out/wal" "$out/export" "$out/runs" "$out/data"
pids=()
cleanup() { for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done; }
trap cleanup EXIT

configs=(temporal temporal+s temporal+lc temporal+s+lc spatial spatial+s+lc)
for i in $(seq 0 $((devices - 1))); do
  "$apps/csslam_generate" --kind=manhattan --poses="$poses" --seed=$((100 + i)) \
    --output="$out/data/d$i.g2o" > /dev/null 2>&1
done

${SERVER_WRAPPER:-} "$apps/csslam_server" --listen=127.0.0.1:"$port" --wal_dir="$out/wal" \
  --export_dir="$out/export" --fsync=always --max_sessions=$((devices + 4)) \
  > "$out/server.out" 2> "$out/server.err" &
server=$!
pids+=("$server")
for _ in $(seq 1 300); do
  grep -q "listening on" "$out/server.out" 2>/dev/null && break
  sleep 0.05
done

start=$(date +%s)
deadline=$((start + seconds))
# One loop per device: replay, goodbye, again, until the deadline.
device_loop() {
  local i=$1 run=0
  local config=${configs[$((i % ${#configs[@]}))]}
  while [ "$(date +%s)" -lt "$deadline" ]; do
    "$apps/csslam_device" --server=127.0.0.1:"$port" --device_id="d$i" \
      --dataset="$out/data/d$i.g2o" --config="$config" --separator_size="$separators" \
      --realtime_factor="$realtime" --progress=false --stream_timeout_s=10 \
      --output_json="$out/runs/d${i}_$run.json" > "$out/runs/d${i}_$run.out" \
      2> "$out/runs/d${i}_$run.err" || echo "d$i run $run exited with status $?" >> "$out/failures.txt"
    run=$((run + 1))
  done
}
loop_pids=()
for i in $(seq 0 $((devices - 1))); do
  device_loop "$i" &
  loop_pids+=("$!")
  pids+=("$!")
done

echo "t_s,rss_mb,threads" > "$out/memory.csv"
while true; do
  now=$(date +%s)
  rss=$(awk '/VmRSS/ {print $2}' "/proc/$server/status")
  threads=$(awk '/Threads/ {print $2}' "/proc/$server/status")
  echo "$((now - start)),$(awk -v k="$rss" 'BEGIN {printf "%.1f", k / 1024}'),$threads" >> "$out/memory.csv"
  alive=0
  for p in "${loop_pids[@]}"; do kill -0 "$p" 2>/dev/null && alive=1; done
  [ "$alive" = 0 ] && break
  sleep 1
done
for p in "${loop_pids[@]}"; do wait "$p" || true; done
kill -TERM "$server"
wait "$server" || echo "the server exited with status $?" >> "$out/failures.txt"
end=$(date +%s)

/usr/bin/python3 - "$out" "$((end - start))" <<'EOF'
import csv, glob, json, re, statistics, sys
out, wall = sys.argv[1], float(sys.argv[2])
err = open(f"{out}/server.err").read()
# Each closed session's step count, in closing order per device id: run r of device d
# is the r-th session of d to close (a device's runs follow one another).
received = {}
for d, n in re.findall(r"session (d\d+): (\d+) steps \(", err):
    received.setdefault(d, []).append(int(n))
runs = sorted(glob.glob(f"{out}/runs/*.json"),
              key=lambda p: [int(x) for x in re.findall(r"d(\d+)_(\d+)\.json", p)[0]])
steps = lost = truncated = unacked = 0
for path in runs:
    d, r = re.findall(r"(d\d+)_(\d+)\.json", path)[0]
    j = json.load(open(path))
    link = j["link"]
    steps += j["steps"]
    truncated += bool(link["history_truncated"])
    unacked += j["steps"] - 1 - link["durable_through"]
    got = received.get(d, [])
    lost += j["steps"] - (got[int(r)] if int(r) < len(got) else 0)
cycles = [(int(n), float(mean), float(mx)) for n, mean, mx in
          re.findall(r"steps \(\d+ resent duplicates ignored\), (\d+) cycles, cycle time mean "
                     r"([0-9.e-]+) s max ([0-9.e-]+) s", err)]
total_cycles = sum(c[0] for c in cycles)
mean_cycle = sum(c[0] * c[1] for c in cycles) / max(total_cycles, 1)
memory = list(csv.DictReader(open(f"{out}/memory.csv")))
rss = [float(m["rss_mb"]) for m in memory]
third = max(len(rss) // 3, 1)
failures = open(f"{out}/failures.txt").read() if __import__("os").path.exists(f"{out}/failures.txt") else ""
print(f"{len(runs)} device runs, {steps} steps in {wall:.0f} s: {steps / wall:.1f} steps/s")
print(f"sessions closed: {len(cycles)}, {total_cycles} cycles, cycle time mean {mean_cycle:.4f} s, "
      f"worst session mean {max((c[1] for c in cycles), default=0):.4f} s, "
      f"max {max((c[2] for c in cycles), default=0):.3f} s")
print(f"server RSS: first third median {statistics.median(rss[:third]):.1f} MB, "
      f"last third median {statistics.median(rss[-third:]):.1f} MB, max {max(rss):.1f} MB")
print(f"steps a device sent that its session did not have at its close: {lost}; "
      f"histories truncated: {truncated}; last steps whose durable ack the device "
      f"left before: {unacked}")
if failures:
    print("failures:\n" + failures)
try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot([float(m["t_s"]) for m in memory], rss)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("server RSS (MB)")
    ax.set_title("csslam_server soak")
    fig.tight_layout()
    fig.savefig(f"{out}/soak.png", dpi=120)
except ImportError:
    pass
sys.exit(1 if lost or truncated or failures else 0)
EOF

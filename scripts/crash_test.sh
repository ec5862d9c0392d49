#!/usr/bin/env bash
# The server's crash test (issue 8): four devices replay their datasets against one
# csslam_server with a write-ahead log; the server is killed with SIGKILL at random
# points KILLS times and restarted on the same port and log directory. After each
# restart every step a device had seen acknowledged durably before the kill must be
# among the steps the server restored; at the end every device must have finished
# with a gapless history and every exported map must hold its dataset's every pose.
#   scripts/crash_test.sh [KILLS=10] [SEED=1] [OUT=out/crash]
# Needs a build (scripts/build.sh; APPS=DIR for another). PORT (default: a free one),
# REALTIME (default 0.25). Also a ctest case (net_crash_recovery, three kills).
set -euo pipefail
cd "$(dirname "$0")/.."
kills=${1:-10}
seed=${2:-1}
out=${3:-out/crash}
apps=${APPS:-build/apps}
data=datasets/data
port=${PORT:-$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')}
realtime=${REALTIME:-0.25}
rm -rf "$out"
mkdir -p "$out/wal" "$out/export" "$out/traj"
RANDOM=$seed
pids=()
cleanup() { for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done; }
trap cleanup EXIT

"$apps/csslam_generate" --kind=manhattan --poses=2000 --seed=7 --output="$out/synth.g2o" \
  > /dev/null 2>&1

server_pid=
start_server() {  # N: server_N.{out,err}
  "$apps/csslam_server" --listen=127.0.0.1:"$port" --wal_dir="$out/wal" \
    --export_dir="$out/export" --fsync=always > "$out/server_$1.out" 2> "$out/server_$1.err" &
  server_pid=$!
  pids+=("$server_pid")
  for _ in $(seq 1 300); do
    grep -q "listening on" "$out/server_$1.out" 2>/dev/null && return 0
    kill -0 "$server_pid" 2>/dev/null || { echo "server $1 exited"; tail "$out/server_$1.err"; exit 1; }
    sleep 0.05
  done
  echo "server $1 did not listen"; exit 1
}

start_server 0
devices=()
files=()
device_pids=()
for spec in "m3500 $data/manhattan.g2o 10 temporal+s+lc" "intel $data/intel.g2o 10 temporal" \
            "synth $out/synth.g2o 10 spatial+s+lc" "grid3d $data/smallGrid3D.g2o 2 temporal"; do
  read -r name file per_step config <<< "$spec"
  devices+=("$name")
  files+=("$file")
  "$apps/csslam_device" --server=127.0.0.1:"$port" --device_id="$name" --dataset="$file" \
    --poses_per_step="$per_step" --config="$config" --realtime_factor="$realtime" \
    --connect_timeout_s=0.3 --stream_timeout_s=2 --progress=false \
    --output_json="$out/$name.json" --trajectory_dir="$out/traj" \
    > "$out/$name.out" 2> "$out/$name.err" &
  device_pids+=("$!")
  pids+=("$!")
done

: > "$out/kills.txt"
for k in $(seq 1 "$kills"); do
  # 0.8 to 2.8 s of service, then a kill at a random instant of whatever it was doing.
  sleep "$(printf '0.%03d' $((RANDOM % 1000)))"
  sleep "$((RANDOM % 2)).$((RANDOM % 10))"
  sleep 0.8
  t=$(date +%s.%N)
  kill -KILL "$server_pid"
  wait "$server_pid" 2>/dev/null || true
  echo "$k $t" >> "$out/kills.txt"
  sleep 0.3
  start_server "$k"
done
for p in "${device_pids[@]}"; do wait "$p" || echo "a device exited with status $?"; done
kill -TERM "$server_pid"
wait "$server_pid" || true

/usr/bin/python3 - "$out" "$kills" "${devices[@]}" "${files[@]}" <<'EOF'
import csv, json, os, re, sys
out, kills = sys.argv[1], int(sys.argv[2])
n = (len(sys.argv) - 3) // 2
devices, datasets = sys.argv[3:3 + n], sys.argv[3 + n:]
kill_times = [float(line.split()[1]) for line in open(f"{out}/kills.txt")]
rows = {d: list(csv.DictReader(open(f"{out}/traj/{d}_link.csv"))) for d in devices}
ok = True
acked_total = restored_total = 0
print(f"{'kill':>4} " + " ".join(f"{d + ' acked/restored':>24}" for d in devices))
for k, t in enumerate(kill_times, start=1):
    err = open(f"{out}/server_{k}.err").read()
    cells = []
    for d in devices:
        acked = -1
        for r in rows[d]:
            if float(r["unix_time_s"]) < t:
                acked = max(acked, int(r["durable_through"]))
        m = re.search(rf"restored device {re.escape(d)} \(.*?\): (\d+) steps", err)
        restored = int(m.group(1)) if m else 0
        # A device that said goodbye before the kill is done: its map was exported and
        # its log removed (checked at the end), unless the kill came first.
        done = any(f"device {d} said goodbye" in open(f"{out}/server_{j}.err").read()
                   for j in range(k)) and not m
        if done:
            cells.append(f"{'done':>24}")
            continue
        if restored < acked + 1:
            ok = False
        acked_total += acked + 1
        restored_total += restored
        cells.append(f"{acked + 1:>11}/{restored:<12}")
    print(f"{k:>4} " + " ".join(cells))
datasets = dict(zip(devices, datasets))
for d in devices:
    j = json.load(open(f"{out}/{d}.json"))
    link = j["link"]
    steps = len(rows[d])
    poses = set()
    for line in open(datasets[d]):
        f = line.split()
        if f and f[0].startswith("VERTEX"):
            poses.add(int(f[1]))
        elif f and f[0].startswith("EDGE"):
            poses.update((int(f[1]), int(f[2])))
    path = f"{out}/export/{d}.g2o"
    exported = set()
    if os.path.exists(path):
        exported = {int(l.split()[1]) for l in open(path) if l.startswith("VERTEX")}
    print(f"{d}: {steps} steps, reconnects {link['reconnects']}, resent {link['steps_resent']}, "
          f"durable through {link['durable_through']}, history truncated "
          f"{link['history_truncated']}, exported map {len(exported)}/{len(poses)} poses, "
          f"steps answered {j['runs'][0]['steps_answered']}, translation error "
          f"{j['runs'][0]['translation_error_m']['mean']:.3f} m")
    if link["history_truncated"] or link["durable_through"] != steps - 1 or exported != poses:
        ok = False
print(f"over {len(kill_times)} kills: {acked_total} steps acknowledged before a kill, "
      f"{restored_total} restored after it; {'no acknowledged step lost' if ok else 'LOST STEPS'}")
sys.exit(0 if ok else 1)
EOF

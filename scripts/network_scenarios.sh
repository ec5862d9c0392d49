#!/usr/bin/env bash
# Issue 7's measured scenarios on loopback, real time (needs a build: scripts/build.sh):
#   scripts/network_scenarios.sh four     four devices at once on one server, full
#                                         length: per-device error and cycle times
#   scripts/network_scenarios.sh outage   M3500 temporal+s+lc, the server killed
#                                         (SIGKILL) at step 100 and restarted on its
#                                         port at step 200: mean error per window
# Outputs in out/scenarios/. PORT (default 50777) for the outage's fixed port.
set -euo pipefail
cd "$(dirname "$0")/.."
apps=build/apps
data=datasets/data
out=out/scenarios
mkdir -p "$out"
wait_port() {  # LOG -> the HOST:PORT the server printed
  for _ in $(seq 100); do
    grep -o '127.0.0.1:[0-9]*' "$1" 2>/dev/null | head -1 && return 0
    sleep 0.1
  done
  echo "the server did not start: $1" >&2
  return 1
}
wait_step() {  # DEVICE_ERR STEP
  until [ -f "$1" ] && tr '\r' '\n' < "$1" | grep -q ": step $2/"; do sleep 0.02; done
}
case "${1:-}" in
  four)
    "$apps/csslam_generate" --kind=manhattan --poses=800 --seed=7 --output="$out/synth.g2o" \
      > /dev/null 2>&1
    "$apps/csslam_server" --listen=127.0.0.1:0 > "$out/four_server.out" 2> "$out/four_server.err" &
    server=$!
    port=$(wait_port "$out/four_server.out")
    common=(--server="$port" --config=temporal+s+lc --realtime_factor=1)
    pids=()
    for spec in "m3500 $data/manhattan.g2o 10" "intel $data/intel.g2o 10" \
                "grid3d $data/smallGrid3D.g2o 5" "synth $out/synth.g2o 10"; do
      read -r name file per_step <<< "$spec"
      "$apps/csslam_device" "${common[@]}" --device_id="$name" --dataset="$file" \
        --poses_per_step="$per_step" --output_json="$out/four_$name.json" \
        > /dev/null 2> "$out/four_$name.err" &
      pids+=("$!")
    done
    wait "${pids[@]}"
    kill -TERM "$server"; wait "$server" || true
    for name in m3500 intel grid3d synth; do
      /usr/bin/python3 -c "
import json, sys
j = json.load(open(sys.argv[1])); r = j['runs'][0]
print('%-7s steps %4d  transl %.4f m  applied %3d  rejected %d  cycle mean %.3f max %.3f s' % (
    sys.argv[2], j['steps'], r['translation_error_m']['mean'], r['summaries_applied'],
    r['summaries_rejected'], r['server_time_s']['mean'], r['server_time_s']['max']))" \
        "$out/four_$name.json" "$name"
    done
    ;;
  outage)
    addr=127.0.0.1:${PORT:-50777}
    "$apps/csslam_server" --listen="$addr" > "$out/outage_s1.out" 2> "$out/outage_s1.err" &
    server=$!
    wait_port "$out/outage_s1.out" > /dev/null
    "$apps/csslam_device" --server="$addr" --device_id=outage --config=temporal+s+lc \
      --output_json="$out/outage.json" --trajectory_dir="$out" --connect_timeout_s=0.3 \
      --stream_timeout_s=2 --progress_period_s=0 > /dev/null 2> "$out/outage_device.err" &
    device=$!
    wait_step "$out/outage_device.err" 100
    kill -KILL "$server"; wait "$server" 2>/dev/null || true
    wait_step "$out/outage_device.err" 200
    "$apps/csslam_server" --listen="$addr" > "$out/outage_s2.out" 2> "$out/outage_s2.err" &
    server=$!
    wait "$device"
    kill -TERM "$server"; wait "$server" || true
    /usr/bin/python3 - "$out/outage_link.csv" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
assert [int(r["step"]) for r in rows] == list(range(len(rows))), "a gap in the answers"
def mean(a, b):
    v = [float(r["translation_error_m"]) for r in rows if a <= int(r["step"]) < b]
    return sum(v) / len(v)
print("%d steps answered; mean translation error (m) per window of steps:" % len(rows))
print("  ".join("%d-%d: %.3f" % (a, b - 1, mean(a, b))
                for a, b in [(0, 100), (100, 200), (200, 250), (250, 300), (300, 350)]))
PY
    ;;
  *)
    echo "usage: $0 four|outage" >&2
    exit 2
    ;;
esac

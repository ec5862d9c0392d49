#!/usr/bin/env bash
# Issue 27 over the network: RUNS times, M3500 cut into 2 devices (csslam_generate
# --kind=split) on one shared map through csslam_server (--maps_file) and two
# csslam_device processes (--map) on loopback, real clocks, each device scored against
# the joint reference in its own frame (--map_reference); then the simulated runtime on
# the same split (csslam_bench --devices=2 --split, its own measured server time and
# the loopback's lag LAG, default 0.2 ms), RUNS times too. Prints each run's per-device
# errors and the server's cycle mean, then the medians; outputs in out/map_network/.
# Usage: scripts/map_network.sh [RUNS (default 3)] [CONFIG (default temporal)]
#        Needs a build (scripts/build.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-3}"
config="${2:-temporal}"
lag="${LAG:-0.0002}"
out=out/map_network
rm -rf "$out"
mkdir -p "$out"
./build/apps/csslam_generate --kind=split --devices=2 --dataset=datasets/data/manhattan.g2o \
  --output="$out/m3500_split" > /dev/null
printf 'm3500 d0,d1 m3500_split.inter_device.txt\n' > "$out/maps"
error() {  # JSON -> mean translation error
  /usr/bin/python3 -c "import json,sys; print('%.3f' % json.load(open(sys.argv[1]))['runs'][0]['translation_error_m']['mean'])" "$1"
}
net0=() net1=() sim0=() sim1=()
printf "%-4s %-22s %-22s %-14s %-22s %-14s\n" run "network d0 / d1 (m)" "applied d0 / d1" \
  "cycle mean (s)" "simulated d0 / d1 (m)" "cycle mean (s)"
for r in $(seq "$runs"); do
  log="$out/server_$r.log"
  ./build/apps/csslam_server --listen=127.0.0.1:0 --maps_file="$out/maps" > "$log" 2>&1 &
  server=$!
  port=""
  for _ in $(seq 100); do
    port=$(grep -o 'listening on 127.0.0.1:[0-9]*' "$log" | head -1 | sed 's/listening on //' || true)
    [ -n "$port" ] && break
    sleep 0.1
  done
  [ -n "$port" ] || { echo "csslam_server did not start: $log"; kill "$server"; exit 1; }
  pids=()
  for d in 0 1; do
    ./build/apps/csslam_device --server="$port" --device_id=d$d --map=m3500 \
      --config="$config" --dataset="$out/m3500_split.device$d.g2o" \
      --map_reference="$out/m3500_split" --progress=false \
      --output_json="$out/network_${r}_d$d.json" > /dev/null 2> "$out/device_${r}_d$d.err" &
    pids+=("$!")
  done
  for p in "${pids[@]}"; do wait "$p"; done
  kill -TERM "$server"; wait "$server" || true
  cycle=$(grep -o "map m3500: .*cycle time mean [0-9.e-]*" "$log" | tail -1 | sed 's/.*mean //')
  applied=$(/usr/bin/python3 -c "import json,sys; print(' / '.join(str(json.load(open(f))['runs'][0]['summaries_applied']) for f in sys.argv[1:]))" \
    "$out/network_${r}_d0.json" "$out/network_${r}_d1.json")
  ./build/apps/csslam_bench --devices=2 --split="$out/m3500_split" --configs="$config" \
    --server_time=measured --comm_lag_s="$lag" --progress=false \
    --output_json="$out/simulated_$r.json" > "$out/simulated_$r.txt" 2>&1
  read -r s0 s1 scycle < <(/usr/bin/python3 -c "
import json,sys
run = json.load(open(sys.argv[1]))['runs'][0]
d = run['devices']
print('%.3f %.3f %.4f' % (d[0]['translation_error_m']['mean'], d[1]['translation_error_m']['mean'], run['server_cycle_wall_s']['mean']))" "$out/simulated_$r.json")
  n0=$(error "$out/network_${r}_d0.json"); n1=$(error "$out/network_${r}_d1.json")
  net0+=("$n0"); net1+=("$n1"); sim0+=("$s0"); sim1+=("$s1")
  printf "%-4s %-22s %-22s %-14s %-22s %-14s\n" "$r" "$n0 / $n1" "$applied" "$cycle" "$s0 / $s1" "$scycle"
done
median() { printf '%s\n' "$@" | sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
printf "%-4s %-22s %-22s %-14s %-22s\n" median "$(median "${net0[@]}") / $(median "${net1[@]}")" "" "" \
  "$(median "${sim0[@]}") / $(median "${sim1[@]}")"

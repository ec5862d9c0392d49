#!/usr/bin/env bash
# The network runtime against the simulated one (issue 7's acceptance): RUNS times,
# a full replay through csslam_server + csslam_device on loopback in real time, then
# the simulation (csslam_run) twice: on that network run's clock (--server_time=trace:
# the steps when the device took them, the same cycle and package times) and with its
# own measured times. Both simulations use the loopback's lag (LAG, default 0.2 ms)
# instead of the paper's 10 ms. Prints one line per run and the medians; outputs in
# out/runtimes/.
# Usage: scripts/compare_runtimes.sh [RUNS (default 5)] [CONFIG (default temporal+s+lc)]
#        [DATASET (default the bundled M3500)]. Needs a build (scripts/build.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-5}"
config="${2:-temporal+s+lc}"
dataset="${3:-datasets/data/manhattan.g2o}"
lag="${LAG:-0.0002}"
out=out/runtimes
mkdir -p "$out"
mean_error() {  # JSON -> mean translation error of the newest pose
  /usr/bin/python3 -c "import json,sys; print('%.4f' % json.load(open(sys.argv[1]))['runs'][0]['translation_error_m']['mean'])" "$1"
}
server_time() {
  /usr/bin/python3 -c "import json,sys; t=json.load(open(sys.argv[1]))['runs'][0]['server_time_s']; print('%.4f/%.3f' % (t['mean'], t['max']))" "$1"
}
printf "%-4s %-12s %-18s %-12s %-18s %-12s %-18s\n" run network "cycle mean/max" \
  sim-its-clock "cycle mean/max" sim-measured "cycle mean/max"
net=() trace=() measured=()
for r in $(seq "$runs"); do
  log="$out/server_$r.log"
  ./build/apps/csslam_server --listen=127.0.0.1:0 > "$log" 2>&1 &
  server=$!
  port=""
  for _ in $(seq 100); do
    port=$(grep -o '127.0.0.1:[0-9]*' "$log" | head -1 || true)
    [ -n "$port" ] && break
    sleep 0.1
  done
  [ -n "$port" ] || { echo "csslam_server did not start: $log"; kill "$server"; exit 1; }
  ./build/apps/csslam_device --server="$port" --device_id=run$r --config="$config" \
    --dataset="$dataset" --output_json="$out/network_$r.json" --trajectory_dir="$out" \
    > "$out/device_$r.log" 2>&1
  kill -TERM "$server"
  wait "$server" || true
  ./build/apps/csslam_run --config="$config" --dataset="$dataset" \
    --server_time=trace:"$out/run${r}_server_times.csv" --comm_lag_s="$lag" \
    --output_json="$out/trace_$r.json" \
    > /dev/null 2>&1
  ./build/apps/csslam_run --config="$config" --dataset="$dataset" --server_time=measured \
    --comm_lag_s="$lag" \
    --output_json="$out/measured_$r.json" > /dev/null 2>&1
  n=$(mean_error "$out/network_$r.json") t=$(mean_error "$out/trace_$r.json")
  m=$(mean_error "$out/measured_$r.json")
  net+=("$n") trace+=("$t") measured+=("$m")
  printf "%-4s %-12s %-18s %-12s %-18s %-12s %-18s\n" "$r" "$n" \
    "$(server_time "$out/network_$r.json")" "$t" "$(server_time "$out/trace_$r.json")" \
    "$m" "$(server_time "$out/measured_$r.json")"
done
median() { printf "%s\n" "$@" | sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
printf "median %-12s %-18s %-12s %-18s %-12s\n" "$(median "${net[@]}")" "" \
  "$(median "${trace[@]}")" "" "$(median "${measured[@]}")"

#!/usr/bin/env bash
# The main job: the paper's benchmark on the bundled M3500 (manhattan.g2o). Builds,
# runs csslam_bench (the paper's seven configurations plus fixed-lag) and prints the
# table beside the paper's; writes JSON, CSV, per-step trajectories and plots to
# out/m3500/. Extra arguments go to csslam_bench (e.g. --server_time=measured).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
out=out/m3500
mkdir -p "$out"
./build/apps/csslam_bench --server_time=fixed:0.085 \
  --output_json="$out/table.json" --output_csv="$out/table.csv" --plot_dir="$out" "$@" \
  | tee "$out/table.txt"
/usr/bin/python3 scripts/plot.py "$out" || echo "plots skipped (python3-matplotlib missing?)"
echo "table, JSON, CSV and plots in $out/"

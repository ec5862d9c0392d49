#!/usr/bin/env bash
# The paper's second experiment (its Table II setting) on our visual-inertial-style
# stand-in: generates the data set (seconds, deterministic), then runs csslam_bench
# with 200 separators, 10 keyframes per step every 0.3 s and a 0.1 s link lag, every
# configuration, and prints the table beside the paper's Table II. A second table runs
# the spatial configurations (and temporal, for reference) with zero lag and zero server
# time on the first 100 steps (a cycle after every step is costly on the whole map).
# Outputs in out/vio/. Extra arguments go to both csslam_bench runs.
set -euo pipefail
cd "$(dirname "$0")/.."
[ "${CSSLAM_SKIP_BUILD:-0}" = 1 ] || bash scripts/build.sh  # already built: CSSLAM_SKIP_BUILD=1
out=out/vio
mkdir -p "$out/zero_lag"
data="$out/vio_seed1.g2o"
# 3000 keyframes, ~12.9k landmarks, ~53.6k 3D observations (20 per keyframe at most).
./build/apps/csslam_generate --kind=vio --seed=1 --observations_per_keyframe=20 \
  --output="$data" --ground_truth_output="$out/vio_seed1_truth.g2o"
common=(--dataset="$data" --separator_size=200 --poses_per_step=10 --step_period_s=0.3
        --snapshot_steps=100,200,299)
./build/apps/csslam_bench "${common[@]}" --comm_lag_s=0.1 --server_time=fixed:1.4 \
  --output_json="$out/table.json" --output_csv="$out/table.csv" --plot_dir="$out" "$@" \
  | tee "$out/table.txt"
./build/apps/csslam_bench "${common[@]}" --comm_lag_s=0 --server_time=fixed:0 \
  --configs=temporal,spatial,spatial+s+lc --max_steps=100 --snapshot_steps=99 \
  --output_json="$out/zero_lag/table.json" --output_csv="$out/zero_lag/table.csv" "$@" \
  | tee "$out/zero_lag/table.txt"
/usr/bin/python3 scripts/plot.py "$out" || echo "plots skipped (python3-matplotlib missing?)"
echo "tables, JSON, CSV and plots in $out/"

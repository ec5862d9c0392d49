#!/usr/bin/env bash
# The paper's second experiment (its Table II setting) on our visual-inertial-style
# stand-in: generates the data set (seconds, deterministic), then runs csslam_bench
# with 200 separators, 10 keyframes per step every 0.3 s and a 0.1 s link lag, every
# configuration, and prints the table beside the paper's Table II. A second table runs
# the spatial configurations (and temporal, for reference) with zero lag and zero server
# time. Both replay the first VIO_STEPS steps (default 100, i.e. 1000 keyframes: about
# 30 minutes on a 2-core machine; VIO_STEPS=300 replays the whole set, several hours).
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
steps="${VIO_STEPS:-100}"
common=(--dataset="$data" --separator_size=200 --poses_per_step=10 --step_period_s=0.3
        --max_steps="$steps" --snapshot_steps=$((steps / 3)),$((2 * steps / 3)),$((steps - 1)))
./build/apps/csslam_bench "${common[@]}" --comm_lag_s=0.1 --server_time=fixed:1.4 \
  --ground_truth="$out/vio_seed1_truth.g2o" --output_json="$out/table.json" --output_csv="$out/table.csv" --plot_dir="$out" "$@" \
  | tee "$out/table.txt"
./build/apps/csslam_bench "${common[@]}" --comm_lag_s=0 --server_time=fixed:0 \
  --configs=temporal,spatial,spatial+s+lc \
  --output_json="$out/zero_lag/table.json" --output_csv="$out/zero_lag/table.csv" "$@" \
  | tee "$out/zero_lag/table.txt"
/usr/bin/python3 scripts/plot.py "$out" || echo "plots skipped (python3-matplotlib missing?)"
echo "tables, JSON, CSV and plots in $out/"

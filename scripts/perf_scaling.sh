#!/bin/bash
# Server cycle and pseudo-ground-truth step against map size (synthetic Manhattan
# worlds, 1k..50k poses): runs bench/perf_benchmark.cc's scaling benchmarks and writes
# OUT/perf_scaling.json, OUT/perf_scaling.md (the table) and OUT/perf_scaling.png.
#   scripts/perf_scaling.sh [BUILD_DIR] [OUT_DIR] [FILTER]
set -euo pipefail
build=${1:-build}
out=${2:-out/perf}
filter=${3:-'BM_ServerScaling|BM_PseudoGroundTruthStep'}
mkdir -p "$out"
cmake --build "$build" -j2 --target csslam_perf_benchmark
"$build/bench/csslam_perf_benchmark" --benchmark_filter="$filter" \
  --benchmark_format=json --benchmark_out="$out/perf_scaling.json" \
  --benchmark_out_format=json >/dev/null
/usr/bin/python3 "$(dirname "$0")/plot.py" --perf "$out/perf_scaling.json" "$out"

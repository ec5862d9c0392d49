#!/bin/bash
# Server cycle and pseudo-ground-truth step against map size (synthetic Manhattan
# worlds, 1k..50k poses): runs bench/perf_benchmark.cc's scaling benchmarks and writes
# OUT/perf_scaling.json, OUT/perf_scaling.md (the table) and OUT/perf_scaling.png.
# With BASE_BUILD_DIR (an older build, e.g. of the base commit), its benchmark runs the
# same filter right after, into OUT/perf_scaling_before.json, and the table and plot
# show both side by side.
#   scripts/perf_scaling.sh [BUILD_DIR] [OUT_DIR] [FILTER] [BASE_BUILD_DIR]
# e.g. the server rows up to 10k only:
#   scripts/perf_scaling.sh build out/perf 'BM_ServerScaling/poses:(1000|2000|5000|10000)/' build_base
set -euo pipefail
build=${1:-build}
out=${2:-out/perf}
filter=${3:-'BM_ServerScaling|BM_PseudoGroundTruthStep'}
base=${4:-}
mkdir -p "$out"
cmake --build "$build" -j2 --target csslam_perf_benchmark
"$build/bench/csslam_perf_benchmark" --benchmark_filter="$filter" \
  --benchmark_format=json --benchmark_out="$out/perf_scaling.json" \
  --benchmark_out_format=json >/dev/null
before=()
if [[ -n "$base" ]]; then
  "$base/bench/csslam_perf_benchmark" --benchmark_filter="$filter" \
    --benchmark_format=json --benchmark_out="$out/perf_scaling_before.json" \
    --benchmark_out_format=json >/dev/null
  before=("$out/perf_scaling_before.json")
fi
/usr/bin/python3 "$(dirname "$0")/plot.py" --perf "$out/perf_scaling.json" "$out" "${before[@]}"

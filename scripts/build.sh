#!/usr/bin/env bash
# Configures and builds csslam (Release) into build/. Extra arguments go to cmake.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release "$@" > build.log 2>&1 || { cat build.log; exit 1; }
cmake --build build -j"$(nproc)" 2>&1 | grep -E "error|warning|Error" -A3 || true
cmake --build build -j"$(nproc)" > /dev/null

#!/usr/bin/env bash
# Builds csslam and runs its unit and integration tests with ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
cd build && ctest --output-on-failure -j"$(nproc)"

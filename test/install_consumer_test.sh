#!/usr/bin/env bash
# Installs the built tree into a temporary prefix and builds a consumer project that
# uses find_package(csslam): the export works from an install, not only in-tree.
set -euo pipefail
build_dir=$1
source_dir=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cmake --install "$build_dir" --prefix "$work/prefix" > "$work/install.log"
# The public API only: the linear-algebra layer (estimator/linear/) is internal.
if [ -e "$work/prefix/include/csslam/estimator/linear" ]; then
  echo "internal headers installed: include/csslam/estimator/linear"; exit 1
fi
[ -f "$work/prefix/include/csslam/base/status.h" ] || { echo "base/status.h not installed"; exit 1; }
cmake -S "$source_dir/test/install_consumer" -B "$work/consumer" \
  -DCMAKE_PREFIX_PATH="$work/prefix" > "$work/configure.log" || { cat "$work/configure.log"; exit 1; }
cmake --build "$work/consumer" > "$work/build.log" || { cat "$work/build.log"; exit 1; }
"$work/consumer/consumer"
# The consumer links BLAS as the tree does (cmake/CsslamLapack.cmake): where the tree's
# executables do without ATLAS' libf77blas (OpenBLAS found), so does the consumer.
if ! ldd "$build_dir/apps/csslam_run" | grep -q libf77blas; then
  if ldd "$work/consumer/consumer" | grep -q libf77blas; then
    echo "the consumer loads ATLAS' libf77blas, the tree does not"; exit 1
  fi
fi
echo "find_package(csslam) consumer built and ran"

#!/usr/bin/env bash
# Fuzzes the libFuzzer targets of fuzz/ (README, "Fuzzing") with ASan, UBSan and leak
# detection, one after another, each for SECONDS (default 60):
#   scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]
# Builds build-fuzz/ with clang (only the libraries the targets need), starts each
# target from its checked-in corpus (fuzz/corpus/TARGET/) and regression inputs
# (fuzz/regressions/TARGET/), keeps what it adds in build-fuzz/corpus/TARGET/, and
# prints its executions, corpus and findings. A crash, leak or hang (-timeout=10 s)
# leaves its input in build-fuzz/findings/TARGET/ and makes the script exit non-zero:
# fix it, then keep the input under fuzz/regressions/TARGET/ (replayed by ctest).
# FUZZ_MERGE=1 afterwards minimizes corpus + new inputs and adds the small ones to
# fuzz/corpus/TARGET/.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(g2o_reader_fuzzer step_fuzzer server_to_device_fuzzer)

mkdir -p build-fuzz
CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCSSLAM_FUZZ=ON -DBUILD_TESTING=OFF \
  -DCSSLAM_BUILD_BENCHMARKS=OFF -DCMAKE_BUILD_TYPE=None -DCMAKE_CXX_FLAGS="-O1 -g" \
  > build-fuzz/build.log 2>&1 || { cat build-fuzz/build.log; exit 1; }
# Eigen's and glog's debug checks stay on (no NDEBUG): an index out of range aborts.
nice cmake --build build-fuzz -j"${FUZZ_BUILD_JOBS:-2}" --target "${targets[@]}" \
  >> build-fuzz/build.log 2>&1 || { tail -40 build-fuzz/build.log; exit 1; }

# No periodic release of freed memory to the OS: under load it alone can outlast the
# hang timeout (a spurious "timeout" inside the allocator).
export ASAN_OPTIONS=detect_leaks=1:allocator_release_to_os_interval_ms=-1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
failed=()
for target in "${targets[@]}"; do
  work=build-fuzz/corpus/$target
  findings=build-fuzz/findings/$target
  log=build-fuzz/$target.log
  mkdir -p "$work" "$findings"
  set +e
  nice build-fuzz/fuzz/"$target" -max_total_time="$seconds" -timeout=10 \
    -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$findings/" \
    "$work" fuzz/corpus/"$target" fuzz/regressions/"$target" > "$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | grep -o '[0-9]*$' || true)
  corpus=$(grep -o 'corp: [0-9]*/[0-9]*[a-zA-Z]*' "$log" | tail -1 || true)
  found=$(ls "$findings" | wc -l)
  echo "$target: ${seconds} s, ${execs:-?} executions, ${corpus:-corp: ?}," \
       "exit $rc, $found finding(s) in $findings (log: $log)"
  if [ "$rc" -ne 0 ]; then
    failed+=("$target")
    grep -E 'ERROR|SUMMARY|Check failed|runtime error|timeout' "$log" | head -5 || true
  elif [ "${FUZZ_MERGE:-0}" = 1 ]; then
    merged=build-fuzz/merged/$target
    rm -rf "$merged" && mkdir -p "$merged"
    build-fuzz/fuzz/"$target" -merge=1 -timeout=10 -rss_limit_mb=2048 "$merged" \
      fuzz/corpus/"$target" "$work" >> "$log" 2>&1
    # The checked-in corpus stays small: the seeds plus the merged inputs of at most
    # FUZZ_MERGE_MAX_BYTES (800) bytes; the rest stays in build-fuzz/corpus/.
    find "$merged" -type f -size -"$(( ${FUZZ_MERGE_MAX_BYTES:-800} + 1 ))"c \
      -exec cp -n {} fuzz/corpus/"$target"/ \;
    echo "$target: corpus merged into fuzz/corpus/$target: $(ls fuzz/corpus/"$target" | wc -l)" \
         "files, $(du -sh fuzz/corpus/"$target" | cut -f1)"
  fi
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: findings in ${failed[*]}"
  exit 1
fi
echo "fuzz: no crash, leak or hang"

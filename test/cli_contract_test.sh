#!/usr/bin/env bash
# The tools' command-line and JSON contracts (DESIGN.md): every key is there, bad
# flags are refused with a message and exit code 2, bad files with their name.
set -euo pipefail
apps=$1
data=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python=/usr/bin/python3

"$apps/csslam_batch" --dataset="$data/tinyGrid3D.g2o" --output_json="$work/batch.json" \
  --output_tum="$work/batch.tum" --output_g2o="$work/batch.g2o" > /dev/null
"$python" - "$work/batch.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
for k in ["dataset", "poses", "edges", "initial_cost", "final_cost", "iterations", "solve_time_s"]:
    assert k in d, "csslam_batch JSON lacks " + k
assert d["poses"] == 9 and d["final_cost"] <= d["initial_cost"]
PY
test "$(grep -vc '^#' "$work/batch.tum")" -eq 9

"$apps/csslam_run" --dataset="$data/manhattan.g2o" --config=temporal+s+lc --max_steps=30 \
  --server_time=fixed:0.085 --cache_dir="$work/cache" --output_json="$work/run.json" \
  --trajectory_dir="$work/traj" > /dev/null 2>&1
"$python" - "$work/run.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
for k in ["dataset", "poses", "steps", "settings", "runs"]:
    assert k in d, "csslam_run JSON lacks " + k
assert d["steps"] == 30 and d["settings"]["config"] == "temporal+s+lc"
r = d["runs"][0]
for k, sub in [("translation_error_m", ["mean", "rmse", "max"]),
               ("rotation_error_rad", ["mean", "rmse", "max"]),
               ("server_time_s", ["mean", "max"]), ("message_floats", ["mean", "total"]),
               ("device_solve_time_s", ["mean", "p99"]), ("device_variables", ["mean", "max"]),
               ("summary_apply_time_s", ["mean", "p99"]),
               ("device_maintenance_time_s", ["mean", "p99"]),
               ("loop_closure_package_time_s", ["mean", "max"])]:
    for s in sub:
        assert s in r[k], "run lacks %s.%s" % (k, s)
for k in ["config", "summaries_applied", "summaries_rejected", "steps_answered"]:
    assert k in r, "run lacks " + k
assert r["steps_answered"] == 30 and r["summaries_applied"] > 0
PY
for f in temporal+s+lc_steps.csv temporal+s+lc_device.tum temporal+s+lc_server.tum; do
  test -s "$work/traj/$f"
done

expect_refusal() {  # expected exit code, phrase, command...
  local code=$1 phrase=$2
  shift 2
  set +e
  "$@" > "$work/out.txt" 2>&1
  local rc=$?
  set -e
  if [ "$rc" -ne "$code" ] || ! grep -q -- "$phrase" "$work/out.txt"; then
    echo "expected exit $code and '$phrase' from: $*"; cat "$work/out.txt"; exit 1
  fi
}
expect_refusal 2 "unknown configuration 'warp'" "$apps/csslam_run" --config=warp
expect_refusal 2 "server_time" "$apps/csslam_run" --server_time=sometimes
printf 'kind,step,seconds\ncycle,3,-1\n' > "$work/bad_trace.csv"
expect_refusal 2 "bad_trace.csv:2: seconds '-1'" "$apps/csslam_run" \
  --server_time=trace:"$work/bad_trace.csv"
expect_refusal 2 "bad_trace.csv:2" "$apps/csslam_bench" --server_time=trace:"$work/bad_trace.csv"
printf 'VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 nan\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n' > "$work/bad.g2o"
expect_refusal 1 "bad.g2o:2" "$apps/csslam_batch" --dataset="$work/bad.g2o"
# The VIO data set: same seed, same bytes; keyframes, landmarks and both edge kinds.
"$apps/csslam_generate" --kind=vio --poses=300 --seed=3 --output="$work/vio_a.g2o"
"$apps/csslam_generate" --kind=vio --poses=300 --seed=3 --output="$work/vio_b.g2o"
cmp -s "$work/vio_a.g2o" "$work/vio_b.g2o"
test "$(grep -c '^VERTEX_SE3:QUAT' "$work/vio_a.g2o")" -eq 300
test "$(grep -c '^EDGE_SE3:QUAT' "$work/vio_a.g2o")" -eq 299
grep -q '^VERTEX_TRACKXYZ' "$work/vio_a.g2o" && grep -q '^EDGE_SE3_TRACKXYZ' "$work/vio_a.g2o"
"$apps/csslam_generate" --kind=vio --poses=300 --observation=pixel --output="$work/vio_p.g2o"
grep -q '^EDGE_SE3_XYZ_PIXEL' "$work/vio_p.g2o"
expect_refusal 2 "observation" "$apps/csslam_generate" --kind=vio --observation=depth \
  --output="$work/x.g2o"
echo "CLI contracts hold"

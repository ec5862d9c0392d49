#!/usr/bin/env bash
# The tools' command-line and JSON contracts (docs/output_contract.md, --help): every key is there, bad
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
for f in temporal+s+lc_steps.csv temporal+s+lc_device.tum temporal+s+lc_server.tum \
    temporal+s+lc_ground_truth.tum temporal+s+lc_ground_truth_map.tum; do
  test -s "$work/traj/$f"
done
# One clock in every trajectory file: each pose its own stamp, and the files pair 1:1 on
# identical timestamps (as evo's association then does), csslam_batch's too.
"$apps/csslam_batch" --dataset="$data/manhattan.g2o" --output_tum="$work/m3500_batch.tum" \
  --max_iterations=1 > /dev/null
"$python" - "$work/traj/temporal+s+lc" "$work/m3500_batch.tum" <<'PY'
import sys
def stamps(path):
    rows = [l.split() for l in open(path) if not l.startswith("#")]
    return [r[0] for r in rows]
base = sys.argv[1]
device, truth = stamps(base + "_device.tum"), stamps(base + "_ground_truth.tum")
server, full = stamps(base + "_server.tum"), stamps(base + "_ground_truth_map.tum")
batch = stamps(sys.argv[2])
assert len(device) == 30 and device == truth, (device[:3], truth[:3])
assert len(full) == 300 and len(set(full)) == 300, len(full)
# The server's map holds what it had integrated by the end: a prefix of the poses.
assert len(server) > 200 and server == full[:len(server)], len(server)
assert set(device) <= set(full)
assert batch[:300] == full and len(set(batch)) == len(batch) == 3500
PY
"$python" - "$work/traj/temporal+s+lc_steps.csv" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
assert len(rows) == 30, len(rows)
for r in rows:
    solve, relin = float(r["device_solve_time_s"]), float(r["relinearization_time_s"])
    dense = float(r["dense_factorization_time_s"])
    # the parts of the step's solve (DeviceSolver's timers nest inside Device's)
    assert 0 <= dense <= relin <= solve, r["step"]
    assert (relin > 0) == (int(r["core_relinearizations"]) > 0), r["step"]
PY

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
# As expect_refusal, and refused before any work: nothing was loaded or run.
expect_early_refusal() {
  expect_refusal "$@"
  if grep -q "loading\|pseudo ground truth\|step [0-9]" "$work/out.txt"; then
    echo "refused only after some work: ${*:3}"; cat "$work/out.txt"; exit 1
  fi
}
expect_refusal 2 "unknown configuration 'warp'" "$apps/csslam_run" --config=warp
# A leftover argument is a usage error, not ignored (csslam_run small.g2o ran M3500).
for tool in csslam_run csslam_bench csslam_batch csslam_device csslam_server csslam_generate; do
  expect_refusal 2 "unexpected argument 'small.g2o'" "$apps/$tool" small.g2o
done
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
expect_refusal 2 "--device_prior_floor must be a finite number in \[0, 1\], got -1" \
  "$apps/csslam_run" --dataset="$data/tinyGrid3D.g2o" --device_prior_floor=-1 \
  --cache_dir="$work/cache"
expect_refusal 2 "--device_prior_floor must be a finite number in \[0, 1\], got nan" \
  "$apps/csslam_bench" --dataset="$data/tinyGrid3D.g2o" --device_prior_floor=nan \
  --cache_dir="$work/cache"
# --- Every tool: --help is the tool's own flags and exits 0, --helpfull everything,
# --version the project's version; an unknown flag or malformed value is a usage error.
for tool in csslam_run csslam_bench csslam_batch csslam_device csslam_server csslam_generate; do
  "$apps/$tool" --help > "$work/help.txt"
  grep -q "^$tool: " "$work/help.txt" && grep -q "Exit status: 0 success; 1 runtime failure" "$work/help.txt" &&
    grep -q "3 refused by the server" "$work/help.txt" \
    || { echo "$tool --help lacks its usage or exit codes"; cat "$work/help.txt"; exit 1; }
  if grep -q -- "--logtostderr\|--flagfile\|--helpxml" "$work/help.txt"; then
    echo "$tool --help lists glog's or gflags' own flags"; exit 1
  fi
  test "$(wc -l < "$work/help.txt")" -lt 120
  if grep -q "9999999\|0000000" "$work/help.txt"; then
    echo "$tool --help prints an unreadable default"; grep "9999999\|0000000" "$work/help.txt"; exit 1
  fi
  "$apps/$tool" --helpfull > "$work/helpfull.txt"
  grep -q -- "-logtostderr" "$work/helpfull.txt"
  "$apps/$tool" --version > "$work/version.txt"
  grep -q "^$tool (csslam) [0-9]\+\.[0-9]\+\.[0-9]\+$" "$work/version.txt"
  expect_refusal 2 "unknown command line flag 'no_such_flag'" "$apps/$tool" --no_such_flag=1
done
grep -q -- "--function_tolerance=1e-14 " <("$apps/csslam_batch" --help)
grep -q -- "--separator_size=300 " <("$apps/csslam_bench" --help)
expect_refusal 2 "illegal value 'abc'" "$apps/csslam_run" --separator_size=abc
expect_refusal 2 "illegal value '2e9'" "$apps/csslam_generate" --poses=2e9 --output="$work/x.g2o"

# --- Flags are checked before any work, and errors name the flag.
fresh="$work/fresh_cache"  # an empty cache: any work would show as "loading"
expect_early_refusal 2 "--separator_size must be in \[1, 100000\], got 0" \
  "$apps/csslam_run" --separator_size=0 --cache_dir="$fresh"
expect_early_refusal 2 "--comm_lag_s must be a finite number in \[0, 3600\], got -1" \
  "$apps/csslam_run" --comm_lag_s=-1 --cache_dir="$fresh"
expect_early_refusal 2 "--server_function_tolerance must be a finite number" \
  "$apps/csslam_run" --server_function_tolerance=nan --cache_dir="$fresh"
expect_early_refusal 2 "--poses_per_step must be in \[1, 1000000\], got 2147483646" \
  "$apps/csslam_run" --poses_per_step=2147483646 --cache_dir="$fresh"
expect_early_refusal 2 "--poses_per_step must be in \[1, 1000000\], got 2147483646" \
  "$apps/csslam_device" --poses_per_step=2147483646 --cache_dir="$fresh"
expect_early_refusal 2 "--step_period_s must be a finite number in (0, 3600]" \
  "$apps/csslam_device" --step_period_s=0 --cache_dir="$fresh"
expect_early_refusal 2 "--runtime must be one of simulated, threaded, got 'quantum'" \
  "$apps/csslam_bench" --runtime=quantum --cache_dir="$fresh"
expect_early_refusal 2 "--device_prior_floor_scope must be one of auto, informed, all, got 'some'" \
  "$apps/csslam_run" --device_prior_floor_scope=some --cache_dir="$fresh"
expect_early_refusal 2 "--device_inline_relinearization must be one of auto, resolve, stop, recenter, got 'never'" \
  "$apps/csslam_bench" --device_inline_relinearization=never --cache_dir="$fresh"
expect_early_refusal 2 "--sweep_separator_sizes: 'x' is not an integer" \
  "$apps/csslam_bench" --sweep_separator_sizes=50,x --cache_dir="$fresh"
expect_early_refusal 2 "--sweep_comm_lag_s: '-1' is not a number" \
  "$apps/csslam_bench" --sweep_comm_lag_s=-1 --cache_dir="$fresh"
expect_early_refusal 2 "--sweep_configs: unknown configuration 'warp'" \
  "$apps/csslam_bench" --sweep_configs=temporal,warp --cache_dir="$fresh"
expect_early_refusal 2 "--perf_variants: unknown variant 'fast'" \
  "$apps/csslam_bench" --perf --perf_variants=fast --cache_dir="$fresh"
expect_early_refusal 2 "give --config or --configs, not both" \
  "$apps/csslam_bench" --config=temporal --configs=spatial --cache_dir="$fresh"
expect_refusal 2 "--function_tolerance must be a finite number" "$apps/csslam_batch" \
  --function_tolerance=nan
expect_refusal 2 "--poses must be in \[2, 10000000\], got 2000000000" "$apps/csslam_generate" \
  --poses=2000000000 --output="$work/x.g2o"
expect_refusal 2 "--grid_size applies to --kind=manhattan and grid3d only" \
  "$apps/csslam_generate" --kind=vio --grid_size=5 --output="$work/x.g2o"
expect_refusal 2 "--observation and --observations_per_keyframe apply to --kind=vio only" \
  "$apps/csslam_generate" --kind=grid3d --observation=pixel --output="$work/x.g2o"
expect_refusal 1 "--dataset: $work is a folder, not a file" "$apps/csslam_batch" --dataset="$work"
expect_early_refusal 1 "--dataset: cannot read $work/none.g2o" "$apps/csslam_run" \
  --dataset="$work/none.g2o" --cache_dir="$fresh"
# Output paths are probed before the run (exit 1: an I/O failure) ...
expect_early_refusal 1 "--output_json: cannot write $work/missing/run.json: no folder" \
  "$apps/csslam_run" --output_json="$work/missing/run.json" --cache_dir="$fresh"
expect_early_refusal 1 "--trajectory_dir: cannot create the folder /dev/null/traj" \
  "$apps/csslam_run" --trajectory_dir=/dev/null/traj --cache_dir="$fresh"
expect_early_refusal 1 "--output_csv: cannot write $work/missing/table.csv: no folder" \
  "$apps/csslam_bench" --output_csv="$work/missing/table.csv" --cache_dir="$fresh"
expect_early_refusal 1 "--plot_dir: cannot create the folder /dev/null/plots" \
  "$apps/csslam_bench" --plot_dir=/dev/null/plots --cache_dir="$fresh"
expect_early_refusal 1 "--output_json: cannot write $work/missing/d.json: no folder" \
  "$apps/csslam_device" --output_json="$work/missing/d.json" --cache_dir="$fresh"
expect_refusal 1 "--output: cannot write $work/missing/x.g2o: no folder" \
  "$apps/csslam_generate" --output="$work/missing/x.g2o"
test ! -e "$fresh" || { echo "a refused run computed a pseudo ground truth"; exit 1; }
# ... and a write that fails later (a full disk) names the file and exits 1.
expect_refusal 1 "cannot write /dev/full: No space left on device" "$apps/csslam_batch" \
  --dataset="$data/tinyGrid3D.g2o" --output_json=/dev/full
expect_refusal 1 "cannot write /dev/full: No space left on device" "$apps/csslam_generate" \
  --poses=20 --output=/dev/full
expect_refusal 1 "bad.g2o:2" "$apps/csslam_run" --dataset="$work/bad.g2o" --cache_dir="$work/cache"
expect_refusal 1 "bad.g2o:2" "$apps/csslam_bench" --dataset="$work/bad.g2o" \
  --cache_dir="$work/cache"
expect_refusal 1 "bad.g2o:2" "$apps/csslam_device" --dataset="$work/bad.g2o" \
  --config=fixed-lag --cache_dir="$work/cache"
# A binary file's bytes are not echoed into an error (shown as \xNN).
printf 'VERTEX_SE2 0 0 0 0\n\x01\x02\xff\xfe\x1b[31mJUNK 1 2\n' > "$work/binary.g2o"
expect_refusal 1 'binary.g2o:2: unknown tag .\\x01\\x02\\xff\\xfe\\x1b\[31mJUNK' \
  "$apps/csslam_batch" --dataset="$work/binary.g2o"
if LC_ALL=C grep -q $'[\x01\x1b\xff]' "$work/out.txt"; then
  echo "binary bytes echoed"; cat -A "$work/out.txt"; exit 1
fi
expect_refusal 1 "--export_dir: cannot create the folder /dev/null/maps" "$apps/csslam_server" \
  --listen=127.0.0.1:0 --export_dir=/dev/null/maps
# The server's runtime failures exit 1 too.
expect_refusal 1 "cannot create /dev/null/wal" "$apps/csslam_server" --listen=127.0.0.1:0 \
  --wal_dir=/dev/null/wal
# A log database out of reach: exit 1 naming it (its password hidden) with libpq's words.
expect_refusal 1 "--wal: cannot connect to the database postgresql://csslam:\*\*\*@127.0.0.1:1/fleet .*Connection refused" \
  "$apps/csslam_server" --listen=127.0.0.1:0 --wal=postgresql://csslam:s3cret@127.0.0.1:1/fleet
grep -q s3cret "$work/out.txt" && { echo "csslam_server echoed the database password"; exit 1; }
expect_refusal 2 "--wal=mysql://db: expected file:DIR, postgresql://" "$apps/csslam_server" \
  --listen=127.0.0.1:0 --wal=mysql://db
expect_refusal 2 "--wal and --wal_dir: give one" "$apps/csslam_server" --listen=127.0.0.1:0 \
  --wal=file:/tmp/a --wal_dir=/tmp/b
# No temporary is left behind, and an output written twice is replaced whole.
"$apps/csslam_batch" --dataset="$data/tinyGrid3D.g2o" --output_json="$work/batch.json" > /dev/null
test -z "$(find "$work" -maxdepth 1 -name '*.tmp.*')"

# --- JSON: settings keep their types (nlohmann-json); csslam_batch records its settings.
"$python" - "$work/run.json" "$work/batch.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))["settings"]
assert s["separator_size"] == 300 and type(s["separator_size"]) is int, s["separator_size"]
assert s["comm_lag_s"] == 0.01 and s["repair_information"] is False and s["progress"] is True
assert s["config"] == "temporal+s+lc" and s["max_steps"] == 30
b = json.load(open(sys.argv[2]))
assert b["settings"]["max_iterations"] == 500 and b["settings"]["function_tolerance"] == 1e-14
PY

# --- csslam_generate says what it wrote.
"$apps/csslam_generate" --kind=manhattan --poses=40 --output="$work/gen.g2o" \
  --ground_truth_output="$work/gen_truth.g2o" > "$work/gen.txt"
grep -q "wrote $work/gen.g2o (noisy graph): 40 poses, [0-9]* edges, 0 landmarks" "$work/gen.txt"
grep -q "wrote $work/gen_truth.g2o (true poses): 40 poses" "$work/gen.txt"

# --- Devices that map together: the split files, and csslam_bench --devices=K's JSON.
"$apps/csslam_generate" --kind=split --devices=3 --dataset="$work/gen.g2o" \
  --output="$work/split" > "$work/split.txt"
for d in 0 1 2; do test -s "$work/split.device$d.g2o"; done
grep -q "wrote $work/split.inter_device.txt (inter-device edges)" "$work/split.txt"
test "$(grep -c '^VERTEX_SE2 0 0 0 0$' "$work/split.device1.g2o")" -eq 1
grep -q '^EDGE_SE2 0:13 1:0 ' "$work/split.inter_device.txt"
test "$(( $(grep -c '^EDGE' "$work/split.device0.g2o") + $(grep -c '^EDGE' "$work/split.device1.g2o") \
  + $(grep -c '^EDGE' "$work/split.device2.g2o") + $(grep -c '^EDGE' "$work/split.inter_device.txt") ))" \
  -eq "$(grep -c '^EDGE' "$work/gen.g2o")"
expect_refusal 2 "--kind=split needs --dataset" "$apps/csslam_generate" --kind=split \
  --output="$work/x"
expect_refusal 2 "--devices applies to --kind=split and vio only" \
  "$apps/csslam_generate" --devices=2 --output="$work/x.g2o"
expect_refusal 2 "--dataset applies to --kind=split only" \
  "$apps/csslam_generate" --kind=vio --dataset="$work/gen.g2o" --output="$work/x.g2o"
expect_refusal 2 "--devices must be in \[1, 64\], got 65" \
  "$apps/csslam_generate" --kind=vio --devices=65 --output="$work/x"
expect_refusal 1 "cannot cut 40 poses into 41 devices" "$apps/csslam_generate" \
  --kind=split --devices=41 --dataset="$work/gen.g2o" --output="$work/x"
"$apps/csslam_bench" --devices=2 --dataset="$data/manhattan.g2o" --configs=temporal,baseline \
  --max_steps=8 --server_time=fixed:0 --comm_lag_s=0 --output_json="$work/map.json" \
  --progress=false > "$work/map.txt" 2> /dev/null
"$python" - "$work/map.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
assert d["devices"] == 2 and [r["config"] for r in d["runs"]] == ["temporal", "baseline"]
for r in d["runs"]:
    assert [e["device_id"] for e in r["devices"]] == [0, 1]
    for k in ["server_time_s", "server_cycle_wall_s", "server_cycles", "ties"]:
        assert k in r, "run lacks " + k
    for e in r["devices"]:
        for where in [e, e["alone"]]:
            for k in ["translation_error_m", "rotation_error_rad"]:
                for s in ["mean", "rmse", "max"]:
                    assert s in where[k], "device lacks %s.%s" % (k, s)
            assert where["steps_answered"] == 8
PY
# The split files feed the same run: the inter-device edges as the server is fed them.
"$apps/csslam_generate" --kind=split --devices=2 --dataset="$data/manhattan.g2o" \
  --output="$work/m2" > /dev/null
"$apps/csslam_bench" --devices=2 --split="$work/m2" --configs=temporal,baseline \
  --max_steps=8 --server_time=fixed:0 --comm_lag_s=0 --output_json="$work/map_split.json" \
  --progress=false > /dev/null 2>&1
"$python" - "$work/map.json" "$work/map_split.json" <<'PY'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
for ra, rb in zip(a["runs"], b["runs"]):
    for ea, eb in zip(ra["devices"], rb["devices"]):
        assert ea["translation_error_m"] == eb["translation_error_m"], (ea, eb)
PY
expect_refusal 1 "m2.device2.g2o" "$apps/csslam_bench" --devices=3 --split="$work/m2"
# Two VIO walkers of one floor (landmarks in each device's graph, place edges between
# them): at zero lag and zero server time each device on the shared map reproduces the
# joint optimum, landmarks and all, once an edge has tied them; alone it does not.
"$apps/csslam_generate" --kind=vio --devices=2 --poses=700 --observations_per_keyframe=12 \
  --output="$work/walkers" --ground_truth_output="$work/walkers_truth" > "$work/walkers.txt"
grep -q "wrote $work/walkers.device1.g2o (noisy graph of device 1): 700 poses, [0-9]* edges, [1-9][0-9]* landmarks" "$work/walkers.txt"
grep -q "wrote $work/walkers_truth.device0.g2o (true poses of device 0): 700 poses" "$work/walkers.txt"
grep -q '^EDGE_SE3:QUAT 0:[0-9]* 1:[0-9]* ' "$work/walkers.inter_device.txt"
"$apps/csslam_bench" --devices=2 --split="$work/walkers" --configs=temporal --separator_size=60 \
  --poses_per_step=50 --max_steps=14 --server_time=fixed:0 --comm_lag_s=0 \
  --output_json="$work/walkers.json" --progress=false > /dev/null 2>&1
"$python" - "$work/walkers.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))["runs"][0]
assert r["ties"] == 1, r["ties"]
for e in r["devices"]:
    assert e["translation_error_m"]["max"] < 1e-5, e["translation_error_m"]  # solver tolerance
    assert e["alone"]["translation_error_m"]["mean"] > 1e-3, e["alone"]["translation_error_m"]
PY
expect_refusal 2 "cannot run on a shared map" "$apps/csslam_bench" --devices=2 \
  --config=fixed-lag
expect_refusal 2 "--devices must be in \[1, 64\], got 0" "$apps/csslam_bench" --devices=0
expect_refusal 2 "--devices takes no --perf" "$apps/csslam_bench" --devices=2 --perf

# --- --ground_truth=FILE (csslam_generate's true poses) scores against them too.
"$apps/csslam_generate" --kind=manhattan --poses=200 --seed=5 --output="$work/world.g2o" \
  --ground_truth_output="$work/world_truth.g2o" > /dev/null
"$apps/csslam_run" --dataset="$work/world.g2o" --ground_truth="$work/world_truth.g2o" \
  --max_steps=12 --cache_dir="$work/cache" --output_json="$work/truth.json" \
  --trajectory_dir="$work/truth_traj" --progress=false > "$work/truth.txt"
grep -q "against the true poses: transl [0-9.]* m" "$work/truth.txt"
"$apps/csslam_bench" --dataset="$work/world.g2o" --ground_truth="$work/world_truth.g2o" \
  --configs=fixed-lag,temporal --max_steps=12 --cache_dir="$work/cache" --progress=false \
  --output_csv="$work/truth.csv" > "$work/truth_table.txt"
grep -q "true.t(m) true.r(rad)" "$work/truth_table.txt"
"$python" - "$work/truth.json" "$work/truth_traj/temporal_steps.csv" "$work/truth.csv" <<'PY'
import csv, json, math, sys
r = json.load(open(sys.argv[1]))["runs"][0]
t, q = r["translation_error_vs_true_m"], r["rotation_error_vs_true_rad"]
assert 0 < t["mean"] <= t["max"] < 100 and 0 < q["mean"] <= q["max"] < math.pi, (t, q)
steps = list(csv.DictReader(open(sys.argv[2])))
assert len(steps) == 12 and float(steps[-1]["translation_error_vs_true_m"]) >= 0
rows = list(csv.DictReader(open(sys.argv[3])))
assert [x["config"] for x in rows] == ["fixed-lag", "temporal"]
assert all(float(x["translation_error_vs_true_m"]) > 0 for x in rows)
PY
expect_refusal 1 "tinyGrid3D.g2o: its poses are SE3" "$apps/csslam_run" \
  --dataset="$work/world.g2o" --ground_truth="$data/tinyGrid3D.g2o" --cache_dir="$work/cache"
expect_refusal 1 "gen_truth.g2o: no pose 40" "$apps/csslam_run" \
  --dataset="$work/world.g2o" --ground_truth="$work/gen_truth.g2o" --cache_dir="$work/cache"
expect_early_refusal 1 "--ground_truth: cannot read $work/none.g2o" "$apps/csslam_bench" \
  --ground_truth="$work/none.g2o" --cache_dir="$fresh"

# --- csslam_bench takes the flags the README gives it; the table starts on its first
# line; a sweep with --configs sweeps those configurations.
"$apps/csslam_bench" --config=temporal --max_steps=4 --cache_dir="$work/cache" \
  --trajectory_dir="$work/bench_traj" --repair_information --runtime=simulated \
  --marginal_linear_term=false --sparse_linear_term=true --device_condense_core=true \
  --server_function_tolerance=1e-10 --realtime_factor=1 --output_csv="$work/bench.csv" \
  > "$work/table.txt" 2> "$work/bench.err"
test -n "$(head -1 "$work/table.txt")" || { echo "table.txt starts with a blank line"; exit 1; }
test -s "$work/bench_traj/temporal_device.tum" && test "$(wc -l < "$work/bench.csv")" -eq 2
"$apps/csslam_bench" --configs=baseline --sweep_separator_sizes=20 --max_steps=4 \
  --cache_dir="$work/cache" --progress=false > "$work/sweep.txt" 2> "$work/sweep.err"
grep -q "^20  *baseline " "$work/sweep.txt"
if grep -q "^20  *temporal" "$work/sweep.txt"; then
  echo "the sweep ran configurations --configs did not ask for"; exit 1
fi
# --- Plots (scripts/plot.py, the system python3 with Debian's matplotlib): one of each
# kind from a short --plot_dir run.
"$apps/csslam_bench" --configs=baseline,temporal --max_steps=12 --cache_dir="$work/cache" \
  --plot_dir="$work/plots" --snapshot_steps=6,11 --sweep_comm_lag_s=0,0.05 --progress=false \
  > /dev/null
"$python" - "$work/plots/plot_info.json" <<'PY'
import json, sys
info = json.load(open(sys.argv[1]))
assert info["dataset"] == "manhattan.g2o" and "W=300" in info["setting"], info
assert [r["config"] for r in info["rows"]] == ["baseline", "temporal"]
PY
"$python" "$(dirname "$0")/../../scripts/plot.py" "$work/plots" > /dev/null
for f in error_over_time.png table.png sweep_comm_lag_s.png map_temporal_step_6.png \
    map_baseline_step_11.png; do
  test -s "$work/plots/$f" || { echo "plot.py did not draw $f"; exit 1; }
done
# --- Progress in a log (stderr not a terminal): whole lines, no carriage returns;
# --progress=false prints none.
if grep -q $'\r' "$work/bench.err"; then echo "carriage returns in a redirected log"; exit 1; fi
grep -q "\[1/1\] temporal: step 4/4, " "$work/bench.err"
# --progress_period_s=0: a line at every step (what scripts wait on).
"$apps/csslam_run" --max_steps=5 --cache_dir="$work/cache" --progress_period_s=0 \
  > /dev/null 2> "$work/every.err"
test "$(grep -c "^temporal: step [1-5]/5, " "$work/every.err")" -ge 5
if grep -q "step [0-9]*/" "$work/sweep.err"; then echo "--progress=false printed progress"; exit 1; fi
# On a terminal (a pty from script(1), where present) progress is one redrawn bar.
if command -v script > /dev/null; then
  script -qec "$apps/csslam_run --max_steps=30 --cache_dir=$work/cache --server_time=fixed:0.085" \
    /dev/null > "$work/tty.txt"
  grep -q $'\r'"temporal: \[#*\.*\] step [0-9]*/30, .* steps/s" "$work/tty.txt" \
    || { echo "no progress bar on a terminal"; cat -A "$work/tty.txt"; exit 1; }
fi
# Admission: without --tokens_file the server listens on loopback only; a bad tokens
# file is refused naming file:line; TLS flags come in pairs and must be readable.
expect_refusal 2 "is not a loopback address" "$apps/csslam_server" --listen=0.0.0.0:0
expect_refusal 2 "is not a loopback address" "$apps/csslam_server" --listen="[::]:0"
printf 'd1 token-of-device-1-0123456789\nd2\n' > "$work/tokens_bad"
expect_refusal 2 "tokens_bad:2: expected DEVICE_ID TOKEN, found 1 field" \
  "$apps/csslam_server" --tokens_file="$work/tokens_bad"
printf 'd1 short\n' > "$work/tokens_short"
expect_refusal 2 "tokens_short:1: the token of device d1 has 5 characters" \
  "$apps/csslam_server" --tokens_file="$work/tokens_short"
: > "$work/tokens_empty"
expect_refusal 2 "tokens_empty: no tokens" "$apps/csslam_server" \
  --tokens_file="$work/tokens_empty"
expect_refusal 2 "cannot read the tokens file" "$apps/csslam_server" \
  --tokens_file="$work/no_such_file"
expect_refusal 2 "--tls_cert and --tls_key go together" "$apps/csslam_server" \
  --tls_cert="$work/tokens_bad"
expect_refusal 2 "--tls_cert: cannot read" "$apps/csslam_server" \
  --tls_cert="$work/no_such.pem" --tls_key="$work/no_such.key"
expect_refusal 2 "--tls_ca: cannot read" "$apps/csslam_device" --tls_ca="$work/no_such.pem" \
  --dataset="$data/tinyGrid3D.g2o"
expect_refusal 2 "--tls_server_name needs --tls_ca" "$apps/csslam_device" \
  --tls_server_name=localhost --dataset="$data/tinyGrid3D.g2o"
# Shared maps (issue 27): a bad map name, a reference the dataset is not part of, a map
# without a server, a maps file that cannot be read or lists a device twice (naming its
# line): usage errors naming the flag, before any work.
expect_early_refusal 2 "--map: only letters" "$apps/csslam_device" --map=a/b \
  --dataset="$data/tinyGrid3D.g2o"
expect_early_refusal 2 "--map: fixed-lag runs without a server" "$apps/csslam_device" --map=m \
  --config=fixed-lag --dataset="$data/tinyGrid3D.g2o"
expect_early_refusal 2 "--map_reference: --dataset=$data/tinyGrid3D.g2o is none of" \
  "$apps/csslam_device" --map_reference="$work/no_such_split" --dataset="$data/tinyGrid3D.g2o"
expect_refusal 2 "--maps_file: the maps file: cannot read" "$apps/csslam_server" \
  --maps_file="$work/no_such_maps"
printf 'm a,b\nn b\n' > "$work/maps_twice"
expect_refusal 2 "maps_twice:2: device b is already a member of map m" "$apps/csslam_server" \
  --maps_file="$work/maps_twice"
# Addresses (issue 24 item 1): a malformed HOST:PORT or a port outside its range is a
# usage error naming the flag, before any work (the device ran them as an outage).
expect_refusal 2 "--listen: 'notanaddress' has no port" "$apps/csslam_server" \
  --listen=notanaddress
expect_refusal 2 "--listen: '127.0.0.1' has no port" "$apps/csslam_server" --listen=127.0.0.1
expect_refusal 2 "--listen: '127.0.0.1:99999': port 99999 is outside \[0, 65535\]" \
  "$apps/csslam_server" --listen=127.0.0.1:99999
expect_refusal 2 "--listen: '127.0.0.1:-1': port '-1' is not a number" "$apps/csslam_server" \
  --listen=127.0.0.1:-1
expect_refusal 2 "--listen: ':50051' has no host" "$apps/csslam_server" --listen=:50051
expect_refusal 2 "--max_streams must be in \[1, 100000\]" "$apps/csslam_server" --max_streams=0
expect_refusal 2 "--summary_hold_steps must be in \[0, 1000\]" "$apps/csslam_server" \
  --summary_hold_steps=-1
expect_refusal 2 "--hello_timeout_s must be in (0, 3600\]" "$apps/csslam_server" \
  --hello_timeout_s=0
expect_refusal 2 "--session_idle_s must be finite and >= 0" "$apps/csslam_server" \
  --session_idle_s=-1
expect_refusal 2 "--session_idle_s must be finite and >= 0" "$apps/csslam_server" \
  --session_idle_s=nan
expect_refusal 2 "--server: 'localhost' has no port" "$apps/csslam_device" --server=localhost \
  --dataset="$data/tinyGrid3D.g2o"
expect_refusal 2 "--server: '127.0.0.1:notaport': port 'notaport' is not a number" \
  "$apps/csslam_device" --server=127.0.0.1:notaport --dataset="$data/tinyGrid3D.g2o"
expect_refusal 2 "--token_file: cannot read $work/no_such_token: No such file" \
  "$apps/csslam_device" --token_file="$work/no_such_token" --dataset="$data/tinyGrid3D.g2o"
expect_refusal 2 "--server: '127.0.0.1:0': port 0 is outside \[1, 65535\]" \
  "$apps/csslam_device" --server=127.0.0.1:1,127.0.0.1:0 --dataset="$data/tinyGrid3D.g2o"
# With a tokens file any address is taken (and the plain channel is warned about).
printf 'd1 token-of-device-1-0123456789\n' > "$work/tokens"
chmod 600 "$work/tokens"
"$apps/csslam_server" --listen=0.0.0.0:0 --tokens_file="$work/tokens" \
  > "$work/server.out" 2> "$work/server.err" &
server_pid=$!
for _ in $(seq 1 100); do
  grep -q "listening on" "$work/server.out" && break
  kill -0 "$server_pid" 2> /dev/null || { cat "$work/server.err"; exit 1; }
  sleep 0.1
done
grep -q "listening on 0.0.0.0:" "$work/server.out" || { echo "server did not listen"; exit 1; }
grep -q "tokens travel unencrypted" "$work/server.err" || { echo "no TLS warning"; exit 1; }
port=$(sed -n 's/.*listening on 0.0.0.0:\([0-9]*\).*/\1/p' "$work/server.out")
# Refused by the server: exit 3. The token is never written (JSON, logs).
expect_refusal 3 "unknown device or wrong token" "$apps/csslam_device" \
  --server=127.0.0.1:"$port" --device_id=d1 --token=wrong-token-0123456789abcdef \
  --dataset="$data/tinyGrid3D.g2o" --poses_per_step=1 --step_period_s=0.2 --cache_dir="$work/cache"
"$apps/csslam_device" --server=127.0.0.1:"$port" --device_id=d1 \
  --token=token-of-device-1-0123456789 --dataset="$data/tinyGrid3D.g2o" --poses_per_step=1 \
  --realtime_factor=10 --cache_dir="$work/cache" --output_json="$work/device.json" \
  --trajectory_dir="$work/device_traj" > "$work/device.out" 2>&1
if grep -rq "token-of-device-1" "$work/device.json" "$work/device.out" "$work/device_traj"; then
  echo "the token was written"; exit 1
fi
"$python" - "$work/device.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
assert d["settings"]["token"] == "(given)", d["settings"]["token"]
assert d["runs"][0]["steps_answered"] == 9 and d["link"]["refused"] is False
PY
kill -TERM "$server_pid"
wait "$server_pid"
echo "CLI contracts hold"

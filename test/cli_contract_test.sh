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
expect_refusal 2 "summary_prior_floor must be finite and >= 0" "$apps/csslam_run" \
  --dataset="$data/tinyGrid3D.g2o" --device_prior_floor=-1 --cache_dir="$work/cache"
expect_refusal 2 "summary_prior_floor must be finite and >= 0" "$apps/csslam_bench" \
  --dataset="$data/tinyGrid3D.g2o" --device_prior_floor=nan --cache_dir="$work/cache"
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
kill -TERM "$server_pid"
wait "$server_pid"
echo "CLI contracts hold"

#!/usr/bin/env bash
# Real csslam_server and csslam_device processes on loopback (ctest, one case per
# entry): net_process_test.sh APPS_DIR DATA_DIR CASE
# Every wait is bounded; servers pick a free port (--listen=127.0.0.1:0) and print it.
set -euo pipefail
apps=$1
data=$2
case_name=$3
work=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  if [ "${KEEP_WORK:-0}" = 1 ]; then echo "work dir kept: $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT
fail() {
  echo "FAIL: $*"
  # Progress lines left out: they would push the log lines that explain a failure out.
  for f in "$work"/*.err; do
    [ -f "$f" ] && { echo "--- $f"; tr '\r' '\n' < "$f" | grep -v ': step [0-9]*/' | tail -n 20; }
  done
  exit 1
}

# start_server NAME [flags...]: sets PORT_<NAME> and PID_<NAME>.
start_server() {
  local name=$1; shift
  local listen=127.0.0.1:0
  local port_var="PORT_$name"
  [ -n "${!port_var:-}" ] && listen=127.0.0.1:${!port_var}
  "$apps/csslam_server" --listen="$listen" "$@" > "$work/$name.out" 2>> "$work/$name.err" &
  local pid=$!
  pids+=("$pid")
  for _ in $(seq 1 200); do
    if grep -q "listening on" "$work/$name.out" 2>/dev/null; then
      printf -v "PORT_$name" '%s' "$(sed -n 's/.*listening on 127.0.0.1:\([0-9]*\).*/\1/p' "$work/$name.out")"
      printf -v "PID_$name" '%s' "$pid"
      return 0
    fi
    kill -0 "$pid" 2>/dev/null || fail "server $name exited before listening"
    sleep 0.1
  done
  fail "server $name did not listen within 20 s"
}

# stop_server NAME: SIGTERM, a clean exit within 30 s.
stop_server() {
  local pid_var="PID_$1"
  local pid=${!pid_var}
  kill -TERM "$pid"
  for _ in $(seq 1 300); do
    if ! kill -0 "$pid" 2>/dev/null; then
      wait "$pid" || fail "server $1 exited with status $? after SIGTERM"
      grep -q "csslam_server: stopped" "$work/$1.err" || fail "server $1 did not stop cleanly"
      return 0
    fi
    sleep 0.1
  done
  fail "server $1 did not stop within 30 s of SIGTERM"
}

# start_device NAME [flags...]: runs in the background, sets DPID_<NAME>.
start_device() {
  local name=$1; shift
  timeout 600 "$apps/csslam_device" --device_id="$name" --output_json="$work/$name.json" \
    --trajectory_dir="$work/traj" --progress_period_s=0 "$@" > "$work/$name.out" 2> "$work/$name.err" &
  pids+=("$!")
  printf -v "DPID_$name" '%s' "$!"
}

wait_device() {
  local pid_var="DPID_$1"
  wait "${!pid_var}" || fail "device $1 exited with status $?"
  cat "$work/$1.out"
}

# wait_device_exit NAME CODE: the device ends with exit status CODE.
wait_device_exit() {
  local pid_var="DPID_$1" rc=0
  wait "${!pid_var}" || rc=$?
  [ "$rc" = "$2" ] || fail "device $1 exited with status $rc, expected $2"
}

# wait_for_step NAME STEP: until the device's progress shows STEP (bounded; generous,
# as a cold pseudo-ground-truth cache is computed before the first step).
wait_for_step() {
  for _ in $(seq 1 6000); do
    if tr '\r' '\n' < "$work/$1.err" | grep -q ": step $2/"; then return 0; fi
    local pid_var="DPID_$1"
    if ! kill -0 "${!pid_var}" 2>/dev/null; then
      tr '\r' '\n' < "$work/$1.err" | grep -q ": step $2/" && return 0
      fail "device $1 exited before step $2"
    fi
    sleep 0.05
  done
  fail "device $1 did not reach step $2 within 300 s"
}

# check_device NAME PYTHON_CONDITIONS: asserts on the device's JSON (r: its run, l: link).
check_device() {
  python3 - "$work/$1.json" "$2" <<'PY' || fail "device $1: $2"
import json, sys
j = json.load(open(sys.argv[1]))
r, l = j["runs"][0], j["link"]
ok = eval(sys.argv[2])
if not ok:
    print(json.dumps({"run": r, "link": l}, indent=1)[:3000])
sys.exit(0 if ok else 1)
PY
}

m3500=$data/manhattan.g2o
case "$case_name" in
  m3500)
    # The full M3500 replay, temporal+s+lc, through one server.
    start_server s
    start_device m3500 --server=127.0.0.1:$PORT_s --config=temporal+s+lc --dataset="$m3500" \
      --realtime_factor=2
    wait_device m3500
    check_device m3500 'r["steps_answered"] == 350 and l["steps_sent"] == 350 and l["reconnects"] == 0'
    check_device m3500 'r["summaries_applied"] > 30 and l["decode_errors"] == 0 and r["loop_closure_packages_applied"] > 0'
    # Connected, far below the fixed-lag smoother's 4.9 m on this data set.
    check_device m3500 'r["translation_error_m"]["mean"] < 2.0'
    stop_server s
    grep -q "session m3500: 350 steps" "$work/s.err" || fail "the session did not log 350 steps"
    ;;
  shared_map)
    # Issue 27: M3500 cut in two devices (csslam_generate --kind=split) on one shared map
    # (csslam_server --maps_file, csslam_device --map), real clocks, each device scored
    # against the joint reference in its own frame (--map_reference). Alone (a session
    # each; csslam_bench --devices=2) device 0 is 2.1 m and device 1 9.8 m off; together
    # in the simulation 0.37-0.40 and 0.81-1.48 m (bench/RESULTS.md, issue 27).
    "$apps/csslam_generate" --kind=split --devices=2 --dataset="$m3500" \
      --output="$work/m3500_split" > /dev/null 2> "$work/generate.err"
    printf '# the shared maps of this test\nm3500 d0,d1 m3500_split.inter_device.txt\n' > "$work/maps"
    start_server s --maps_file="$work/maps" --wal_dir="$work/wal" --export_dir="$work/export"
    for d in 0 1; do
      start_device d$d --server=127.0.0.1:$PORT_s --map=m3500 --config=temporal \
        --dataset="$work/m3500_split.device$d.g2o" --map_reference="$work/m3500_split"
    done
    wait_device d0
    wait_device d1
    for d in 0 1; do
      check_device d$d 'r["steps_answered"] == 175 and l["steps_sent"] == 175 and not l["refused"] and l["decode_errors"] == 0'
      check_device d$d 'r["summaries_applied"] > 20 and r["summaries_rejected"] == 0 and j["map"] == "m3500"'
    done
    check_device d0 'r["translation_error_m"]["mean"] < 1.0'
    check_device d1 'r["translation_error_m"]["mean"] < 3.0'
    stop_server s
    grep -q "map m3500: 350 steps" "$work/s.err" || fail "the map did not log 350 steps"
    grep -q "1 ties, 399 inter-device edges entered" "$work/s.err" || fail "the devices were not tied"
    [ "$(grep -c "said goodbye to map m3500" "$work/s.err")" = 2 ] || fail "not every device said goodbye"
    python3 - "$work/export/maps/m3500" <<'PY' || fail "the exported joint map"
import sys
lines = open(sys.argv[1] + "/joint.g2o").read().split("\n")
vertices = sum(1 for l in lines if l.startswith("VERTEX_SE2"))
span = 1 << 40
inter = 0
for l in lines:
    if l.startswith("EDGE_SE2"):
        a, b = int(l.split()[1]), int(l.split()[2])
        inter += (a < span) != (b < span)
assert vertices == 3500 and inter == 399, (vertices, inter)
PY
    ;;
  shared_map_restart)
    # The shared map's server killed (SIGKILL) mid-run and restarted on its port and its
    # write-ahead log: the map is restored from its members' logs (--wal_dir/maps/m3500),
    # both devices resume and resend what it lacks, and the exported joint map holds
    # every pose of both and the edges between them.
    "$apps/csslam_generate" --kind=split --devices=2 --dataset="$m3500" \
      --output="$work/m3500_split" > /dev/null 2> "$work/generate.err"
    printf 'm3500 d0,d1 m3500_split.inter_device.txt\n' > "$work/maps"
    start_server s --maps_file="$work/maps" --wal_dir="$work/wal" --export_dir="$work/export"
    for d in 0 1; do
      start_device d$d --server=127.0.0.1:$PORT_s --map=m3500 --config=temporal \
        --dataset="$work/m3500_split.device$d.g2o" --map_reference="$work/m3500_split" \
        --connect_timeout_s=0.3 --stream_timeout_s=2 --realtime_factor=0.5
    done
    wait_for_step d0 40
    kill -KILL "$PID_s"
    wait "$PID_s" 2>/dev/null || true
    [ -f "$work/wal/maps/m3500/d0.wal" ] && [ -f "$work/wal/maps/m3500/d1.wal" ] || fail "no member logs"
    wait_for_step d0 60
    start_server s --maps_file="$work/maps" --wal_dir="$work/wal" --export_dir="$work/export"
    grep -q "restored map m3500 (temporal): [1-9][0-9]* steps" "$work/s.err" || fail "the map was not restored"
    wait_device d0
    wait_device d1
    for d in 0 1; do
      check_device d$d 'r["steps_answered"] == 175 and l["reconnects"] >= 1 and l["history_truncated"] is False and not l["refused"]'
      # None refused but as late: the restored map's first summary, of the last step its
      # log had, may reach the device after the old server's summary of that same step.
      check_device d$d 'l["summaries_rejected"] == 0 and r["summaries_applied"] > 10'
    done
    for d in 0 1; do
      python3 - "$work/traj/d${d}_link.csv" <<'PY' || fail "link CSV of d$d"
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
assert [int(r["step"]) for r in rows] == list(range(175)), "a gap in the per-step answers"
off = [int(r["step"]) for r in rows if r["connected"] == "0"]
assert off, "the device never saw the link down"
# After the restart the restored map's summaries cover steps after the outage.
assert int(rows[-1]["last_summary_step"]) > max(off), rows[-1]
print("outage steps %d..%d, last summary step %s" % (min(off), max(off), rows[-1]["last_summary_step"]))
PY
    done
    stop_server s
    python3 - "$work/export/maps/m3500" <<'PY' || fail "the exported joint map"
import sys
lines = open(sys.argv[1] + "/joint.g2o").read().split("\n")
vertices = sum(1 for l in lines if l.startswith("VERTEX_SE2"))
span = 1 << 40
inter = sum(1 for l in lines if l.startswith("EDGE_SE2")
            and (int(l.split()[1]) < span) != (int(l.split()[2]) < span))
assert vertices == 3500 and inter == 399, (vertices, inter)
PY
    ;;
  shared_map_refused)
    # A device naming a map it is not a member of: refused (exit 3), its reason in the
    # JSON, every step still answered alone.
    printf 'alpha a0\nbeta b0\n' > "$work/maps"
    start_server s --maps_file="$work/maps"
    start_device a0 --server=127.0.0.1:$PORT_s --map=beta --config=temporal --max_steps=20
    wait_device_exit a0 3
    check_device a0 'l["refused"] and "device a0 is not a member of map beta" in l["last_error"] and r["steps_answered"] == 20'
    grep -q "device a0 is not a member of map beta" "$work/a0.err" || fail "no reason on stderr"
    stop_server s
    ;;
  four_devices)
    # Four devices with different data sets on one server at once: each gets its own
    # session and its own correct result (a summary of another map would be refused).
    "$apps/csslam_generate" --kind=manhattan --poses=800 --seed=7 --output="$work/synth.g2o" \
      > /dev/null 2> "$work/generate.err"
    start_server s
    common="--server=127.0.0.1:$PORT_s --config=temporal+s+lc --realtime_factor=1"
    start_device m3500 $common --dataset="$m3500" --max_steps=100
    start_device intel $common --dataset="$data/intel.g2o" --max_steps=100
    start_device grid3d $common --dataset="$data/smallGrid3D.g2o" --poses_per_step=5
    start_device synth $common --dataset="$work/synth.g2o" --max_steps=80
    for d in m3500 intel grid3d synth; do wait_device $d; done
    check_device m3500 'r["steps_answered"] == 100 and r["summaries_applied"] > 10 and r["summaries_rejected"] == 0 and r["translation_error_m"]["mean"] < 0.5'
    check_device intel 'r["steps_answered"] == 100 and r["summaries_applied"] > 10 and r["summaries_rejected"] == 0 and r["translation_error_m"]["mean"] < 0.5'
    check_device grid3d 'r["steps_answered"] == j["steps"] and r["summaries_applied"] > 3 and r["summaries_rejected"] == 0 and r["translation_error_m"]["mean"] < 0.5'
    check_device synth 'r["steps_answered"] == 80 and r["summaries_applied"] > 10 and r["summaries_rejected"] == 0 and r["translation_error_m"]["mean"] < 0.5'
    stop_server s
    [ "$(grep -c "said goodbye" "$work/s.err")" = 4 ] || fail "not every device said goodbye"
    ;;
  server_restart)
    # The server killed (SIGKILL: no goodbye) for a stretch and restarted on its port:
    # the device answers every step, reconnects, resends what the new server lacks,
    # and gets summaries again.
    start_server s
    start_device d --server=127.0.0.1:$PORT_s --config=temporal+s+lc --dataset="$m3500" \
      --max_steps=250 --realtime_factor=1 --connect_timeout_s=0.3 --stream_timeout_s=2
    wait_for_step d 50
    kill -KILL "$PID_s"
    wait "$PID_s" 2>/dev/null || true
    wait_for_step d 100
    start_server s
    wait_device d
    check_device d 'r["steps_answered"] == 250 and l["reconnects"] >= 1 and l["steps_resent"] > 0'
    check_device d 'l["connect_failures"] >= 1 and l["history_truncated"] is False and l["refused"] is False'
    python3 - "$work/traj/d_link.csv" <<'PY' || fail "link CSV"
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
steps = [int(r["step"]) for r in rows]
assert steps == list(range(250)), "a gap in the per-step answers"
off = [int(r["step"]) for r in rows if r["connected"] == "0"]
assert off, "the device never saw the link down"
last = rows[-1]
# After the restart the new server's summaries cover steps after the outage.
assert int(last["last_summary_step"]) > max(off), last
print("outage steps %d..%d, last summary step %s" % (min(off), max(off), last["last_summary_step"]))
PY
    stop_server s
    ;;
  server_paused)
    # The server stopped (SIGSTOP: a hung or overloaded server, connections open) and
    # continued: the device times the stream out, keeps answering, and on reconnect
    # resumes its live session, resending only what the session lacks.
    start_server s
    start_device d --server=127.0.0.1:$PORT_s --config=temporal+s+lc --dataset="$m3500" \
      --max_steps=250 --realtime_factor=1 --connect_timeout_s=0.3 --stream_timeout_s=1
    wait_for_step d 50
    kill -STOP "$PID_s"
    wait_for_step d 130
    kill -CONT "$PID_s"
    wait_device d
    check_device d 'r["steps_answered"] == 250 and l["reconnects"] >= 1 and l["stream_timeouts"] >= 1'
    grep -q "device d resumed" "$work/s.err" || fail "the session was not resumed"
    stop_server s
    grep -q "session d: 250 steps" "$work/s.err" || fail "the session did not get exactly 250 steps"
    ;;
  link_delay)
    # Every message down held 0.1 s by the server: no summary is applied before it
    # could have arrived, and the device still answers every step.
    start_server s --link_delay_s=0.1
    start_device d --server=127.0.0.1:$PORT_s --config=temporal+s+lc --dataset="$m3500" \
      --max_steps=100 --realtime_factor=1
    wait_device d
    check_device d 'r["steps_answered"] == 100 and r["summaries_applied"] > 5'
    # Each summary's age (the push of its server step to its arrival, both real time on
    # the device) is at least the delay; per-step scheduled times would not do on a
    # loaded machine, where a step is processed later than scheduled.
    check_device d 'l["summary_age_s_min"] >= 0.1 - 1e-3'
    stop_server s
    ;;
  two_servers)
    # Two servers, four devices spread by hash(device_id) % 2 over --server=a,b; then
    # one server is stopped and its devices fail over to the other.
    start_server a
    start_server b
    servers="127.0.0.1:$PORT_a,127.0.0.1:$PORT_b"
    for d in d0 d1 d2 d3; do
      start_device $d --server=$servers --config=temporal+s+lc --dataset="$m3500" \
        --max_steps=150 --realtime_factor=1 --connect_timeout_s=0.3 --stream_timeout_s=2
    done
    wait_for_step d0 40
    opened_a=$(grep -c " opened " "$work/a.err" || true)
    opened_b=$(grep -c " opened " "$work/b.err" || true)
    [ "$opened_a" -ge 1 ] && [ "$opened_b" -ge 1 ] || fail "devices not spread: a $opened_a, b $opened_b"
    kill -KILL "$PID_a"
    wait "$PID_a" 2>/dev/null || true
    for d in d0 d1 d2 d3; do wait_device $d; done
    for d in d0 d1 d2 d3; do
      check_device $d 'r["steps_answered"] == 150 and r["summaries_applied"] > 10'
    done
    # Every device ended on b: those of a moved there.
    [ "$(grep -c "said goodbye" "$work/b.err")" = 4 ] || fail "not every device ended on b"
    stop_server b
    ;;
  refused_token)
    # Admission: a wrong token, no token, and another device's valid token are each
    # refused; the device says so at once, answers every step alone (fixed-lag), writes
    # its JSON with the refusal and exits 3 at the end (issue 23 item 7: it exited
    # mid-run with steps unanswered and no JSON); an unreachable server (a link fault)
    # leaves it running alone with exit 0.
    token_a=token-of-device-a-0123456789
    token_b=token-of-device-b-9876543210
    printf '# test devices\na %s\nb %s\n' "$token_a" "$token_b" > "$work/tokens"
    chmod 600 "$work/tokens"
    start_server s --tokens_file="$work/tokens"
    common="--server=127.0.0.1:$PORT_s --config=temporal+s+lc --dataset=$m3500 --max_steps=250"
    # Each named after its case, presenting the device id of a or b.
    start_device wrong $common --device_id=a --token=wrong-token-of-enough-length
    start_device missing $common --device_id=b
    start_device others $common --device_id=a --token=$token_b  # b's token, a's session
    for d in wrong missing others; do
      wait_device_exit $d 3
      grep -q "csslam_device: server refused: device [ab]: unknown device or wrong token (at step" \
        "$work/$d.err" || fail "device $d did not say at once why it was refused"
      check_device $d 'r["steps_answered"] == 250 and l["refused"] is True and "unknown device or wrong token" in l["last_error"]'
    done
    [ "$(grep -c "refused a device from .*: device .: unknown device or wrong token" \
      "$work/s.err")" = 3 ] || fail "the server did not log three refusals with the peer"
    grep -q "$token_b" "$work/s.err" && fail "the server logged a token"
    # The right token is admitted (read from a file: not on the command line).
    printf '%s\n' "$token_a" > "$work/token_a"
    start_device a $common --token_file="$work/token_a" --max_steps=60 --realtime_factor=2
    wait_device a
    check_device a 'l["connections"] == 1 and l["refused"] is False and r["summaries_applied"] > 3'
    # A link fault is not a refusal: nothing listens on port 1; the device runs alone.
    start_device c --server=127.0.0.1:1 --config=temporal --dataset=$m3500 --max_steps=20 \
      --token=$token_a --connect_timeout_s=0.2
    wait_device c
    check_device c 'l["connections"] == 0 and l["connect_failures"] >= 1 and l["refused"] is False and r["steps_answered"] == 20'
    stop_server s
    ;;
  tls)
    # TLS with a self-signed certificate for localhost / 127.0.0.1: a device with the
    # certificate as its CA is admitted; a plain channel, another CA, or a name the
    # certificate does not carry cannot connect (a link fault: exit 0, no connection).
    tls_cert() {  # NAME: NAME.pem and NAME.key
      openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 1 \
        -subj "/CN=localhost" -addext "subjectAltName=DNS:localhost,IP:127.0.0.1" \
        -keyout "$work/$1.key" -out "$work/$1.pem" 2> "$work/openssl.err" ||
        fail "openssl: $(cat "$work/openssl.err")"
    }
    tls_cert server
    tls_cert other
    token=token-of-device-d-0123456789
    printf 'd %s\nplain %s\nother %s\nnamed %s\n' $token $token $token $token > "$work/tokens"
    chmod 600 "$work/tokens"
    start_server s --tokens_file="$work/tokens" --tls_cert="$work/server.pem" \
      --tls_key="$work/server.key"
    common="--server=127.0.0.1:$PORT_s --config=temporal+s+lc --dataset=$m3500 --token=$token"
    start_device d $common --tls_ca="$work/server.pem" --max_steps=60 --realtime_factor=2
    start_device named $common --tls_ca="$work/server.pem" --tls_server_name=localhost \
      --max_steps=20
    wait_device d
    wait_device named
    check_device d 'l["connections"] == 1 and r["summaries_applied"] > 3 and l["decode_errors"] == 0'
    check_device named 'l["connections"] == 1'
    lost="--max_steps=20 --connect_timeout_s=0.3"
    start_device plain $common $lost
    start_device other $common $lost --tls_ca="$work/other.pem"
    start_device wrongname $common $lost --tls_ca="$work/server.pem" \
      --tls_server_name=elsewhere.example
    for d in plain other wrongname; do
      wait_device $d
      check_device $d 'l["connections"] == 0 and l["connect_failures"] >= 1 and l["refused"] is False and r["steps_answered"] == 20'
    done
    # The server answers: the devices say the handshake failed, not "cannot reach"
    # (issue 23 item 12).
    for d in other wrongname; do
      check_device $d '"the TLS handshake with 127.0.0.1:" in l["last_error"] and "the server is reachable" in l["last_error"]'
    done
    stop_server s
    [ "$(grep -c "said goodbye" "$work/s.err")" = 2 ] || fail "expected two sessions over TLS"
    ;;
  exclusive)
    # One server per port and per log folder (issue 23 item 2): a second server on a
    # port in use, or on a --wal_dir a live server holds, refuses to start (exit 2,
    # saying why); the lock of a killed server is taken over, and released on exit.
    start_server a --wal_dir="$work/wal"
    expect_exit() {  # CODE PHRASE NAME server-flags...: the server exits at once with CODE
      local code=$1 phrase=$2 name=$3 rc=0
      shift 3
      timeout 20 "$apps/csslam_server" "$@" > "$work/$name.out" 2> "$work/$name.err" || rc=$?
      [ "$rc" = "$code" ] || fail "server $name exited with $rc, expected $code"
      grep -qi -- "$phrase" "$work/$name.err" || fail "server $name did not say '$phrase'"
    }
    expect_exit 2 "--listen=127.0.0.1:$PORT_a: address already in use" same_port \
      --listen=127.0.0.1:$PORT_a --wal_dir="$work/wal_other"
    expect_exit 2 "--wal_dir: $work/wal is in use by another csslam_server (pid $PID_a)" \
      same_wal --listen=127.0.0.1:0 --wal_dir="$work/wal"
    grep -q "listening on" "$work/same_wal.out" && fail "the second server listened"
    kill -KILL "$PID_a"
    wait "$PID_a" 2>/dev/null || true
    start_server b --wal_dir="$work/wal"  # a crashed holder's lock: taken over
    stop_server b
    start_server c --wal_dir="$work/wal"  # released on a clean exit
    stop_server c
    ;;
  log_unavailable)
    # The server cannot create a session's log (as on a full disk; here a directory
    # holds the log's name): the device is told to come back, not refused (issue 23
    # item 4). It keeps answering, retries with backoff, and is served once the log can
    # be created; every step ends durably logged.
    start_server s --wal_dir="$work/wal"
    mkdir -p "$work/wal/d.wal.new"
    start_device d --server=127.0.0.1:$PORT_s --config=temporal+s+lc --dataset="$m3500" \
      --max_steps=350 --realtime_factor=1 --connect_timeout_s=0.3
    wait_for_step d 60
    grep -q "device d not admitted for now: the server cannot log this session now" \
      "$work/s.err" || fail "the server did not say why it did not admit the device"
    rmdir "$work/wal/d.wal.new"
    wait_device d
    check_device d 'r["steps_answered"] == 350 and l["refused"] is False and l["connections"] == 1'
    check_device d 'l["durable_through"] == 349 and r["summaries_applied"] > 0 and l["last_error"] == ""'
    # grep without -q reads to the end: -q's early exit would kill tr with SIGPIPE, and
    # pipefail would then fail the check now and then.
    tr '\r' '\n' < "$work/d.err" | grep "ended the stream before a welcome: d: the server cannot log" \
      > /dev/null || fail "the device did not log the server's reason"
    stop_server s
    ;;
  big_hello)
    # A stranger's 15 MB Hellos (issue 23 item 10): refused by gRPC on the default
    # --max_message_mb=1 (a step is a few kB), six times, and the server does not keep
    # them: it ends less than three messages' worth larger. gRPC reads a message's frames
    # before it checks the size and the allocator caches some of those pages per thread
    # (measured: 2-23 MB after six, 21 MB after three once under CI's load), so the bound
    # is on what would be kept, not on the allocator.
    start_server s
    rss() { sed -n 's/^VmRSS:[[:space:]]*\([0-9]*\).*/\1/p' /proc/$PID_s/status; }
    before=$(rss)
    for i in 1 2 3 4 5 6; do
      "${STRANGER:?the hello_less_streams tool (ctest sets STRANGER)}" \
        --server=127.0.0.1:$PORT_s --hello_bytes=15000000 > "$work/big$i.out" 2>&1
      grep -q "Received message larger than max (15000017 vs. 1048576)" "$work/big$i.out" ||
        fail "the 15 MB Hello was not refused by size: $(cat "$work/big$i.out")"
    done
    sleep 1
    after=$(rss)
    echo "server resident before ${before} kB, after six 15 MB Hellos ${after} kB"
    [ $((after - before)) -lt 44000 ] || fail "the server kept $((after - before)) kB"
    start_device d --server=127.0.0.1:$PORT_s --config=temporal --dataset="$m3500" \
      --max_steps=60 --realtime_factor=4
    wait_device d
    check_device d 'r["steps_answered"] == 60 and l["connections"] == 1'
    stop_server s
    ;;
  stall)
    # A stranger holds 300 streams that never say Hello, reopening each one the server
    # ends (issue 23 item 5). With room for them all (--max_streams=400) they are ended
    # after --hello_timeout_s; with room for 100 the oldest without a Hello makes room
    # for a new stream and the server's threads stay bounded. Either way a real device
    # is admitted and served meanwhile, and SIGTERM ends the server within seconds
    # while the stranger goes on (before: 2000 streams took 2010 threads, locked every
    # device out, and SIGTERM hung).
    for max_streams in 400 100; do
      name=s$max_streams
      start_server $name --hello_timeout_s=2 --max_streams=$max_streams
      port_var=PORT_$name pid_var=PID_$name
      "${STRANGER:?the hello_less_streams tool (ctest sets STRANGER)}" \
        --server=127.0.0.1:${!port_var} --streams=300 --seconds=300 \
        > "$work/stranger$max_streams.out" 2> "$work/stranger$max_streams.err" &
      stranger=$!
      pids+=("$stranger")
      sleep 3
      threads=$(sed -n 's/^Threads:[[:space:]]*//p' /proc/${!pid_var}/status)
      echo "--max_streams=$max_streams: server threads under 300 Hello-less streams: $threads"
      [ "$threads" -lt $((max_streams + 100)) ] || fail "the server holds $threads threads"
      start_device d$max_streams --server=127.0.0.1:${!port_var} --config=temporal+s+lc \
        --dataset="$m3500" --max_steps=150 --realtime_factor=1 --connect_timeout_s=0.3
      wait_device d$max_streams
      check_device d$max_streams 'r["steps_answered"] == 150 and l["connections"] >= 1 and l["acked_through"] == 149 and r["summaries_applied"] > 5'
      if [ $max_streams = 400 ]; then
        grep -q "streams that sent no Hello within 2 s" "$work/$name.err" ||
          fail "the server did not end the Hello-less streams"
      else
        grep -q "streams without a Hello ended to make room" "$work/$name.err" ||
          fail "the server did not make room"
      fi
      kill -0 "$stranger" 2>/dev/null || fail "the stranger stopped early"
      kill -TERM "${!pid_var}"
      for _ in $(seq 1 100); do kill -0 "${!pid_var}" 2>/dev/null || break; sleep 0.1; done
      kill -0 "${!pid_var}" 2>/dev/null && fail "the server did not exit within 10 s of SIGTERM"
      wait "${!pid_var}" || fail "the server exited with status $? after SIGTERM"
      grep -q "csslam_server: stopped" "$work/$name.err" || fail "the server did not stop cleanly"
      kill -KILL "$stranger"
      wait "$stranger" 2>/dev/null || true
    done
    ;;
  idle)
    # A device that vanishes without a goodbye (SIGKILL) no longer holds its session
    # forever (issue 23 item 6): after --session_idle_s its map is exported and its
    # log removed, and the one session slot serves the next device.
    start_server s --wal_dir="$work/wal" --export_dir="$work/export" --session_idle_s=2 \
      --max_sessions=1
    start_device a --server=127.0.0.1:$PORT_s --config=temporal+s+lc --dataset="$m3500" \
      --max_steps=300 --realtime_factor=1
    wait_for_step a 60
    kill -KILL "$(pgrep -P "$DPID_a")"  # the device itself, not its timeout wrapper
    wait "$DPID_a" 2>/dev/null || true
    for _ in $(seq 1 300); do
      grep -q "session a had no stream for 2 s" "$work/s.err" && [ ! -e "$work/wal/a.wal" ] && break
      sleep 0.1
    done
    grep -q "session a had no stream for 2 s (--session_idle_s): closing it" "$work/s.err" ||
      fail "the idle session was not closed"
    [ -s "$work/export/a.g2o" ] && [ -s "$work/export/a.map" ] || fail "no exported map of a"
    [ ! -e "$work/wal/a.wal" ] || fail "the log of a was kept after a durable export"
    start_device b --server=127.0.0.1:$PORT_s --config=temporal+s+lc --dataset="$m3500" \
      --max_steps=40 --realtime_factor=2
    wait_device b
    check_device b 'l["refused"] is False and l["connections"] == 1 and l["durable_through"] == 39'
    stop_server s
    ;;
  log_cut)
    # The server's log loses durably acknowledged steps (killed, its log cut short, as
    # a damaged log is): the device, which forgot those steps after their Ack, says that
    # the server lost them, not that its own buffer was too small (issue 23 item 12).
    start_server s --wal_dir="$work/wal"
    start_device d --server=127.0.0.1:$PORT_s --config=temporal+s+lc --dataset="$m3500" \
      --max_steps=300 --realtime_factor=1 --connect_timeout_s=0.3 --stream_timeout_s=2
    wait_for_step d 100
    kill -KILL "$PID_s"
    wait "$PID_s" 2>/dev/null || true
    truncate -s 2000 "$work/wal/d.wal"
    start_server s --wal_dir="$work/wal"
    wait_device d
    check_device d 'r["steps_answered"] == 300 and l["history_truncated"] is True'
    check_device d '"which a server had acknowledged as logged" in l["last_error"] and "max_buffered_steps" not in l["last_error"]'
    stop_server s
    ;;
  idle_return)
    # A device that comes back after its idle session was closed (here: stopped with
    # SIGSTOP past --session_idle_s) resumes it: the server pages the session in from
    # its exported map, and the device resends only what it lacks (no history lost).
    start_server s --wal_dir="$work/wal" --export_dir="$work/export" --session_idle_s=1 \
      --stream_timeout_s=1.5
    start_device d --server=127.0.0.1:$PORT_s --config=temporal+s+lc --dataset="$m3500" \
      --max_steps=300 --realtime_factor=1 --stream_timeout_s=2 --connect_timeout_s=0.3
    wait_for_step d 60
    device=$(pgrep -P "$DPID_d")  # the device itself, not its timeout wrapper
    kill -STOP "$device"
    for _ in $(seq 1 200); do
      grep -q "session d had no stream" "$work/s.err" && [ ! -e "$work/wal/d.wal" ] && break
      sleep 0.1
    done
    grep -q "session d had no stream for 1 s" "$work/s.err" || fail "the session was not closed"
    [ -s "$work/export/d.map" ] && [ ! -e "$work/wal/d.wal" ] || fail "not exported, or log kept"
    kill -CONT "$device"
    wait_device d
    check_device d 'r["steps_answered"] == 300 and l["history_truncated"] is False and l["reconnects"] >= 1 and l["durable_through"] == 299 and l["refused"] is False'
    grep -q "imported the map of d from $work/export" "$work/s.err" || fail "not paged in"
    grep -q "device d resumed" "$work/s.err" || fail "the session was not resumed"
    stop_server s
    ;;
  haproxy)
    # HAProxy (deploy/haproxy.cfg, plaintext HTTP/2) in front of three servers: each
    # device's stream goes where its csslam-device-id header hashes to, the same server
    # on every connection; a drained server (SIGUSR1) reports NOT_SERVING through the
    # gRPC health service, leaves the rotation and stops; its devices then go elsewhere,
    # the others stay where they were (consistent hashing).
    command -v haproxy > /dev/null || fail "no haproxy (scripts/setup.sh)"
    for s in a b c; do start_server $s --drain_s=3; done
    "$apps/csslam_health" 127.0.0.1:$PORT_a || fail "csslam_health: a is not SERVING"
    "$apps/csslam_health" 127.0.0.1:1 2> /dev/null && fail "csslam_health: port 1 is SERVING"
    proxy=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    CSSLAM_LISTEN=127.0.0.1:$proxy CSSLAM_HEALTH=$apps/csslam_health \
      CSSLAM_SERVER1=127.0.0.1:$PORT_a CSSLAM_SERVER2=127.0.0.1:$PORT_b \
      CSSLAM_SERVER3=127.0.0.1:$PORT_c \
      haproxy -db -f "$(dirname "$0")/../../deploy/haproxy.cfg" > "$work/haproxy.out" 2> "$work/haproxy.err" &
    pids+=("$!")
    sleep 2.5  # two health checks: every server up
    ids="d0 d1 d2 d3 d4 d5"
    round() {  # N: every device of $ids once through the proxy, 20 steps
      for d in $ids; do
        start_device $d --server=127.0.0.1:$proxy --config=temporal --dataset="$m3500" \
          --max_steps=20 --realtime_factor=4 --connect_timeout_s=0.5
      done
      for d in $ids; do wait_device $d > /dev/null; check_device $d 'r["steps_answered"] == 20 and l["connections"] >= 1'; done
    }
    where() {  # DEVICE: the servers that opened its sessions
      for s in a b c; do grep -q "device $1 opened" "$work/$s.err" && printf '%s' $s; done; echo
    }
    round
    declare -A first
    for d in $ids; do first[$d]=$(where $d); [ ${#first[$d]} = 1 ] || fail "$d on servers '${first[$d]}'"; done
    used=$(for d in $ids; do echo ${first[$d]}; done | sort -u | wc -l)
    [ "$used" -ge 2 ] || fail "six devices all on one server: not routed by device id"
    round
    for d in $ids; do [ "$(where $d)" = "${first[$d]}" ] || fail "$d moved: ${first[$d]} then $(where $d)"; done
    # Drain the server of d0.
    victim=${first[d0]}
    pid_var="PID_$victim"
    kill -USR1 "${!pid_var}"
    port_var="PORT_$victim"
    sleep 0.3
    "$apps/csslam_health" 127.0.0.1:${!port_var} 2> "$work/health.err" && fail "a draining server is SERVING"
    grep -q "not SERVING" "$work/health.err" || fail "csslam_health: $(cat "$work/health.err")"
    wait "${!pid_var}" || fail "the drained server exited with status $?"
    grep -q "draining (SIGUSR1)" "$work/$victim.err" || fail "no drain logged"
    grep -q "csslam_server: stopped" "$work/$victim.err" || fail "the drained server did not stop cleanly"
    sleep 1.5
    # Every device again: the drained server's move elsewhere, the others stay where they
    # were (consistent hashing: a server leaving moves only its own share).
    round
    for d in $ids; do
      if [ "${first[$d]}" = "$victim" ]; then
        [ "$(where $d | tr -d "$victim")" != "" ] || fail "$d was not served elsewhere after the drain"
      else
        [ "$(where $d)" = "${first[$d]}" ] ||
          fail "$d moved when $victim left: ${first[$d]} then $(where $d) (not consistent hashing)"
      fi
    done
    for s in a b c; do [ $s != $victim ] && stop_server $s; done
    ;;
  haproxy_tokens)
    # Admission through HAProxy (issue 26): servers with --tokens_file behind the proxy;
    # a device with its token is served through it, a wrong token and a missing one are
    # refused with the server's reason, carried back through the proxy (exit 3). One
    # server listens on IPv6 loopback: HAProxy's checks reach it (csslam_health adds the
    # brackets HAProxy leaves off) and csslam_health takes [::1]:PORT.
    command -v haproxy > /dev/null || fail "no haproxy (scripts/setup.sh)"
    token_a=token-of-device-a-0123456789
    token_b=token-of-device-b-9876543210
    printf 'a %s\nb %s\n' "$token_a" "$token_b" > "$work/tokens"
    chmod 600 "$work/tokens"
    for s in s1 s2; do start_server $s --tokens_file="$work/tokens"; done
    "$apps/csslam_server" --listen='[::1]:0' --tokens_file="$work/tokens" > "$work/s3.out" \
      2>> "$work/s3.err" &
    PID_s3=$!
    pids+=("$PID_s3")
    for _ in $(seq 1 200); do grep -q "listening on" "$work/s3.out" 2>/dev/null && break; sleep 0.1; done
    PORT_s3=$(sed -n 's/.*listening on \[::1\]:\([0-9]*\).*/\1/p' "$work/s3.out")
    [ -n "$PORT_s3" ] || fail "the IPv6 server did not listen: $(cat "$work/s3.out")"
    "$apps/csslam_health" "[::1]:$PORT_s3" || fail "csslam_health [::1]:PORT: not SERVING"
    "$apps/csslam_health" 127.0.0.1 0 ::1 "$PORT_s3" || fail "csslam_health PROXY_ADDR PROXY_PORT ::1 PORT"
    rc=0; "$apps/csslam_health" "::1:$PORT_s3" 2> "$work/health.err" || rc=$?
    [ $rc = 2 ] && grep -q "in brackets" "$work/health.err" || fail "an unbracketed IPv6 address: rc $rc, $(cat "$work/health.err")"
    rc=0; "$apps/csslam_health" 127.0.0.1 0 ::1 99999 2> "$work/health.err" || rc=$?
    [ $rc = 2 ] && grep -q "server port '99999'" "$work/health.err" || fail "a bad port: rc $rc"
    proxy=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    CSSLAM_LISTEN=127.0.0.1:$proxy CSSLAM_HEALTH=$apps/csslam_health \
      CSSLAM_SERVER1=127.0.0.1:$PORT_s1 CSSLAM_SERVER2=127.0.0.1:$PORT_s2 \
      CSSLAM_SERVER3="[::1]:$PORT_s3" CSSLAM_STATS_SOCKET="$work/haproxy.sock" \
      haproxy -db -f "$(dirname "$0")/../../deploy/haproxy.cfg" > "$work/haproxy.out" 2> "$work/haproxy.err" &
    pids+=("$!")
    # Every server UP by HAProxy's checks, the IPv6 one too (HAProxy's own view).
    up=""
    for _ in $(seq 1 100); do
      up=$(python3 "$(dirname "$0")/../../scripts/haproxy_servers.py" "$work/haproxy.sock" \
        2>/dev/null || true)
      [ "$up" = "s1=UP s2=UP s3=UP" ] && break
      sleep 0.2
    done
    [ "$up" = "s1=UP s2=UP s3=UP" ] || fail "HAProxy's view of the servers: '$up'"
    common="--server=127.0.0.1:$proxy --config=temporal --dataset=$m3500 --max_steps=40 --connect_timeout_s=0.5"
    printf '%s\n' "$token_a" > "$work/token_a"
    start_device a $common --token_file="$work/token_a" --realtime_factor=2
    start_device wrong $common --device_id=b --token=wrong-token-of-enough-length
    start_device missing $common --device_id=a
    wait_device a > /dev/null
    check_device a 'l["connections"] == 1 and l["refused"] is False and r["steps_answered"] == 40 and r["summaries_applied"] > 3'
    for d in wrong missing; do
      wait_device_exit $d 3
      check_device $d 'l["refused"] is True and "unknown device or wrong token" in l["last_error"] and r["steps_answered"] == 40'
    done
    [ "$(cat "$work"/s[123].err | grep -c "refused a device from .*: device .: unknown device or wrong token")" = 2 ] \
      || fail "the servers did not log two refusals"
    for s in s1 s2 s3; do stop_server $s; done
    ;;
  *)
    echo "unknown case $case_name"; exit 2 ;;
esac
echo "PASS $case_name"

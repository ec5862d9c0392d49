#!/usr/bin/env bash
# The fleet's failover test (issue 26): a temporary PostgreSQL cluster holding the
# session logs, HAProxy (deploy/haproxy.cfg) in front of three csslam_server processes
# (--wal=postgresql://...), four devices connecting through HAProxy only. Mid-run the
# server holding the most devices is killed (SIGKILL); once its devices have moved, the
# busiest survivor is drained (SIGUSR1: health NOT_SERVING, stop after --drain_s).
# Checked at the end:
#  - every device answered every step, its history whole, every step durably acked;
#  - every step a device saw durably acknowledged before the kill was in the database
#    right after it (queried then), and was restored by the server the device reached
#    next (its "restored device ..." line); the same for the drain;
#  - every exported map holds every pose and every edge of its data set, and the
#    database's csslam_maps holds the same two files' contents; no session log is left;
#  - no summary refused as missing a separator;
#  - accuracy: each device's mean error from the kill to the end within 10% (or 1 cm)
#    of an undisturbed run's over the same steps (STRICT_ACCURACY=0: reported only).
#   scripts/fleet_test.sh [OUT=out/fleet]
# MODE=list: the same without HAProxy and PostgreSQL, for comparison: the devices spread
# themselves over --server=a,b,c and each server logs to files of its own (--wal_dir);
# the figures are printed, the checks are not enforced (a moved device starts afresh).
# TLS=1 (default): HAProxy terminates TLS (a self-signed certificate for 127.0.0.1),
# devices connect with --tls_ca (one without it is checked not to connect); TLS=0:
# plaintext HTTP/2.
# The undisturbed run: the same four devices against one more server (no proxy, no
# fault, its own file log), started with the fleet's devices and run beside them, so
# that both meet the same load (a reference run afterwards met another machine: round
# 7's misses); the fleet's devices start once HAProxy has every server in its rotation
# (else a device's first steps went offline), the kill's and the drain's times count
# from their first steps. Every server runs with --summary_hold_steps=HOLD (default 3):
# the summary of step s lands at the device's step s + HOLD in both runs as long as its
# cycle is done by then, and REALTIME (default 0.0125: a step every 1.6 s) leaves
# M3500's loop-closure cycles that margin on this loaded 2-core machine (at 0.05 and 0.025 they
# missed it under load and the two runs' summaries fell apart: bench/RESULTS.md, "Fleet
# (issue 26)", round 8), so the two runs differ by the failover. Every device is
# compared, whether or not it kept its clock (the hold ties summaries to steps); the
# columns "late" (steps taken a step period late) and "schedule" (steps from the kill
# whose newest summary differs between the runs) say how far the load and the
# failover moved them. The drained server's unsent summaries go with the session to
# the next server, a spatial or SE(3) session's too when the device's Hello names the
# last summary sent or one of the few sent before it (those after it are sent again:
# the cut stream lost them; Session::Attach); the column "hand-over" says which (kept,
# resent N, discarded). HOLD=0: summaries as they come (the comparison then swings by
# more than 10% run to run). The fleet's servers replay a restored history in one
# cycle with the device's resend; a resent history without a log still goes in chunks
# of CATCH_UP steps (--catch_up_chunk_steps, default 30 here, 10 by default).
# Needs a build (APPS=DIR, default build/apps), haproxy and PostgreSQL (setup.sh);
# runs itself under net/test/with_postgres.sh. Also a ctest case (fleet_failover).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${CSSLAM_PG_URI:-}" ]; then
  exec bash net/test/with_postgres.sh bash "$0" "$@"
fi
out=${1:-out/fleet}
apps=${APPS:-build/apps}
tls=${TLS:-1}
mode=${MODE:-fleet}
realtime=${REALTIME:-0.0125}
hold=${HOLD:-3}
catch_up=${CATCH_UP:-30}
# The drained server stops this long after the signal: longer than HAProxy takes to mark
# it down and cut its streams (two failed checks, 1.5-2 s here), so that each session is
# handed over as its stream ends, with what it had not sent yet (stopping first, it
# would cut the streams itself and its devices' reconnects reach it again, a hand-over
# of 1.4 s: bench/RESULTS.md, "Fleet (issue 26)", round 4, run 12).
drain_s=${DRAIN_S:-5}
# The kill comes this long after the start and the drain as long after it: ~20 and ~40
# steps in, whatever REALTIME.
phase_s=$(python3 -c "print(0.4 / $realtime)")
# DRAIN_AFTER_S: the drain this long after the kill instead (to land the hand-over on
# given steps: 46 s at REALTIME 0.0125 puts M3500's on its loop closures, steps 60-68).
drain_after_s=${DRAIN_AFTER_S:-$phase_s}
data=datasets/data
command -v haproxy > /dev/null || { echo "fleet_test: no haproxy (scripts/setup.sh)"; exit 1; }
command -v psql > /dev/null || { echo "fleet_test: no psql (scripts/setup.sh)"; exit 1; }
# HAProxy runs csslam_health for its checks: without it every server stays down (503s).
for tool in csslam_generate csslam_server csslam_device csslam_health; do
  [ -x "$apps/$tool" ] || { echo "fleet_test: no $apps/$tool (build it, or set APPS)"; exit 1; }
done
rm -rf "$out"
mkdir -p "$out/export" "$out/traj"
out=$(cd "$out" && pwd)
pids=()
cleanup() { for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done; }
trap cleanup EXIT
die() {
  echo "fleet_test: FAIL: $*"
  for f in "$out"/*.err; do echo "--- $f"; tail -n 15 "$f"; done
  exit 1
}
free_port() {
  python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

"$apps/csslam_generate" --kind=manhattan --poses=1200 --seed=7 --output="$out/synth.g2o" \
  > /dev/null 2> "$out/generate.err" || die "csslam_generate: $(cat "$out/generate.err")"

declare -A server_pid server_port
start_server() {  # NAME
  local wal=$CSSLAM_PG_URI
  [ "$mode" = list ] && wal=file:$out/wal_$1
  "$apps/csslam_server" --listen=127.0.0.1:0 --wal="$wal" --export_dir="$out/export" \
    --drain_s="$drain_s" --summary_hold_steps="$hold" --catch_up_chunk_steps="$catch_up" \
    > "$out/$1.out" 2> "$out/$1.err" &
  server_pid[$1]=$!
  pids+=("$!")
  for _ in $(seq 1 300); do
    if grep -q "listening on" "$out/$1.out" 2>/dev/null; then
      server_port[$1]=$(sed -n 's/.*listening on 127.0.0.1:\([0-9]*\).*/\1/p' "$out/$1.out")
      return 0
    fi
    kill -0 "${server_pid[$1]}" 2>/dev/null || die "server $1 exited before listening"
    sleep 0.05
  done
  die "server $1 did not listen"
}
for s in s1 s2 s3; do start_server $s; done
# The undisturbed reference: one server, no proxy, no fault, the same flags but its own
# file log, run at the same time as the fleet (its devices start with the fleet's), so
# that both see the same load: a reference run after the fleet met another machine.
"$apps/csslam_server" --listen=127.0.0.1:0 --wal="file:$out/wal_base" \
  --summary_hold_steps="$hold" --catch_up_chunk_steps="$catch_up" > "$out/base.out" \
  2> "$out/base.err" &
base_pid=$!
pids+=("$base_pid")
for _ in $(seq 1 300); do grep -q "listening on" "$out/base.out" 2>/dev/null && break; sleep 0.05; done
base_port=$(sed -n 's/.*listening on 127.0.0.1:\([0-9]*\).*/\1/p' "$out/base.out")
[ -n "$base_port" ] || die "the undisturbed run's server did not listen"

if [ "$mode" = fleet ]; then
  proxy_port=$(free_port)
  device_tls=()
  if [ "$tls" = 1 ]; then
    openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 1 \
      -subj "/CN=localhost" -addext "subjectAltName=DNS:localhost,IP:127.0.0.1" \
      -keyout "$out/proxy.key" -out "$out/proxy.crt" 2> "$out/openssl.log"
    cat "$out/proxy.crt" "$out/proxy.key" > "$out/proxy.pem"
    export CSSLAM_TLS_PEM="$out/proxy.pem"
    device_tls=(--tls_ca="$out/proxy.crt")
  fi
  export CSSLAM_LISTEN=127.0.0.1:$proxy_port CSSLAM_HEALTH=$(cd "$apps" && pwd)/csslam_health
  export CSSLAM_SERVER1=127.0.0.1:${server_port[s1]} CSSLAM_SERVER2=127.0.0.1:${server_port[s2]}
  export CSSLAM_SERVER3=127.0.0.1:${server_port[s3]}
  export CSSLAM_STATS_SOCKET=$out/haproxy.sock
  haproxy -db -f deploy/haproxy.cfg > "$out/haproxy.out" 2> "$out/haproxy.err" &
  pids+=("$!")
  proxy_pid=$!
  # Every server in the rotation (two passed health checks) before a device starts: a
  # device that connected late would take its first steps offline, which the reference's
  # devices do not.
  up=""
  for _ in $(seq 1 300); do
    up=$(python3 scripts/haproxy_servers.py "$CSSLAM_STATS_SOCKET" 2>/dev/null || true)
    [ "$up" = "s1=UP s2=UP s3=UP" ] && break
    kill -0 $proxy_pid 2>/dev/null || die "haproxy exited"
    sleep 0.1
  done
  [ "$up" = "s1=UP s2=UP s3=UP" ] ||
    die "HAProxy did not take the three servers into its rotation (its view: '$up')"
fi

devices=()
files=()
device_pids=()
# start_devices PREFIX ADDRESS [FLAGS...]: the four devices, about 120 steps each (~190 s
# at REALTIME 0.0125); their JSON as PREFIXNAME.json, their CSVs in PREFIXtraj/.
start_devices() {
  local prefix=$1 address=$2; shift 2
  devices=()
  files=()
  device_pids=()
  mkdir -p "$out/${prefix}traj"
  for spec in "m3500 $data/manhattan.g2o 30 temporal+s+lc" "intel $data/intel.g2o 15 temporal" \
              "synth $out/synth.g2o 10 spatial+s+lc" "grid3d $data/smallGrid3D.g2o 1 temporal"; do
    read -r name file per_step config <<< "$spec"
    devices+=("$name")
    files+=("$file")
    "$apps/csslam_device" --server="$address" "$@" --device_id="$name" \
      --dataset="$file" --poses_per_step="$per_step" --config="$config" \
      --realtime_factor="$realtime" --connect_timeout_s=0.3 --stream_timeout_s=2 \
      --progress=false --output_json="$out/$prefix$name.json" --trajectory_dir="$out/${prefix}traj" \
      > "$out/$prefix$name.out" 2> "$out/$prefix$name.err" &
    device_pids+=("$!")
    pids+=("$!")
  done
}
if [ "$mode" = fleet ] && [ "$tls" = 1 ]; then
  # TLS is terminated at the proxy: a device without the certificate as its CA never
  # connects (it runs alone, exit 0), one with it does (below).
  "$apps/csslam_device" --server=127.0.0.1:$proxy_port --device_id=plain --max_steps=10 \
    --config=temporal --dataset="$data/manhattan.g2o" --connect_timeout_s=0.3 --progress=false \
    --output_json="$out/plain.json" > "$out/plain.out" 2> "$out/plain.err" || die "device plain"
  python3 -c "import json, sys; l = json.load(open(sys.argv[1]))['link']; sys.exit(0 if l['connections'] == 0 and l['connect_failures'] >= 1 else 1)" \
    "$out/plain.json" || die "a device without the proxy's certificate connected through TLS"
fi
if [ "$mode" = fleet ]; then
  start_devices "" 127.0.0.1:$proxy_port "${device_tls[@]}"
else
  start_devices "" "127.0.0.1:${server_port[s1]},127.0.0.1:${server_port[s2]},127.0.0.1:${server_port[s3]}"
fi
fleet_pids=("${device_pids[@]}")
start_devices base_ 127.0.0.1:$base_port
base_pids=("${device_pids[@]}")

# The server each device's session is on now (its latest "opened"/"resumed" line).
holders() {  # prints "SERVER COUNT" for each live server
  python3 - "$out" "$@" <<'PY'
import re, sys, os
out, live = sys.argv[1], sys.argv[2:]
last = {}
for s in live:
    for i, line in enumerate(open(f"{out}/{s}.err", errors="replace")):
        m = re.search(r"\] server: device (\S+) (opened|resumed)", line)
        t = re.match(r"[IWE](\d{8} \d\d:\d\d:\d\d\.\d+)", line)
        if m and t:
            if m.group(1) not in last or last[m.group(1)][0] < t.group(1):
                last[m.group(1)] = (t.group(1), s)
counts = {s: 0 for s in live}
for d, (_, s) in last.items():
    counts[s] += 1
for s in live:
    print(s, counts[s])
PY
}
busiest() { holders "$@" | sort -k2,2nr -k1,1 | head -1 | cut -d' ' -f1; }

# The kill's and the drain's times count from the devices' first steps (a device loads
# its dataset first: seconds under load).
for _ in $(seq 1 1200); do
  [ "$(holders s1 s2 s3 | awk '{n += $2} END {print n}')" = 4 ] && break
  sleep 0.05
done
sleep "$phase_s"
victim=$(busiest s1 s2 s3)
echo "devices per server before the kill: $(holders s1 s2 s3 | tr '\n' ' ')"
echo "kill -KILL $victim"
kill_t=$(date +%s.%N)
kill -KILL "${server_pid[$victim]}"
wait "${server_pid[$victim]}" 2>/dev/null || true
# What the database holds right after the kill (steps only grow until a goodbye).
if [ "$mode" = fleet ]; then
  psql "$CSSLAM_PG_URI" -At -F' ' \
    -c "SELECT device_id, count(*), max(step) FROM csslam_steps GROUP BY device_id" \
    > "$out/db_after_kill.txt" || die "psql"
else
  : > "$out/db_after_kill.txt"
fi
survivors=()
for s in s1 s2 s3; do [ "$s" != "$victim" ] && survivors+=("$s"); done
sleep "$drain_after_s"
drained=$(busiest "${survivors[@]}")
echo "devices per server before the drain: $(holders "${survivors[@]}" | tr '\n' ' ')"
echo "kill -USR1 $drained (drain)"
drain_t=$(date +%s.%N)
kill -USR1 "${server_pid[$drained]}"
wait "${server_pid[$drained]}" || die "the drained server $drained exited with status $?"
grep -q "csslam_server: stopped" "$out/$drained.err" || die "$drained did not stop cleanly"
last=
for s in "${survivors[@]}"; do [ "$s" != "$drained" ] && last=$s; done
for p in "${fleet_pids[@]}"; do wait "$p" || die "a device exited with status $?"; done
kill -TERM "${server_pid[$last]}"
wait "${server_pid[$last]}" || die "server $last exited with status $?"
if [ "$mode" = fleet ]; then
  psql "$CSSLAM_PG_URI" -At -c "SELECT count(*) FROM csslam_sessions" > "$out/db_at_end.txt"
  psql "$CSSLAM_PG_URI" -At -F' ' -c "SELECT device_id, md5(g2o), md5(map) FROM csslam_maps" \
    > "$out/db_maps.txt"
  kill -TERM $proxy_pid
fi

for p in "${base_pids[@]}"; do wait "$p" || die "an undisturbed device exited with status $?"; done
kill -TERM $base_pid
wait $base_pid || die "the undisturbed run's server exited with status $?"

python3 - "$out" "$mode" "$victim" "$kill_t" "$drained" "$drain_t" "$last" "${devices[@]}" "${files[@]}" <<'EOF'
import collections, csv, json, os, re, sys
out, mode, victim, kill_t, drained, drain_t, last = sys.argv[1:8]
kill_t, drain_t = float(kill_t), float(drain_t)
strict = os.environ.get("STRICT_ACCURACY", "1") != "0"
rest = sys.argv[8:]
n = len(rest) // 2
devices, datasets = rest[:n], dict(zip(rest[:n], rest[n:]))
rows = {d: list(csv.DictReader(open(f"{out}/traj/{d}_link.csv"))) for d in devices}
base_rows = {d: list(csv.DictReader(open(f"{out}/base_traj/{d}_link.csv"))) for d in devices}
db = {l.split()[0]: int(l.split()[1]) for l in open(f"{out}/db_after_kill.txt") if l.strip()}
ok = True
def acked_before(d, t):
    a = -1
    for r in rows[d]:
        if float(r["unix_time_s"]) < t:
            a = max(a, int(r["durable_through"]))
    return a
def restores(server, d):
    """(glog time, N) of each 'restored device D ...: N steps' line of SERVER."""
    return [(m.group(1), int(m.group(2))) for m in
            re.finditer(rf"^[IWE](\d{{8}} [\d:.]+) .*restored device {re.escape(d)} \(.*?\): "
                        rf"(\d+) steps from ",
                        open(f"{out}/{server}.err", errors="replace").read(), re.M)]
def moved(d, server):
    return any(re.search(rf"\] server: device {re.escape(d)} (opened|resumed)", l)
               for l in open(f"{out}/{server}.err", errors="replace"))
print(f"killed {victim}, drained {drained}, ended on {last}")
print(f"{'device':>8} {'acked@kill':>10} {'in db':>6} {'restored':>9} {'acked@drain':>11} "
      f"{'restored':>9} {'steps':>6} {'answered':>8} {'durable':>8} {'poses':>11} {'edges':>11} "
      f"{'offline':>7} {'lag':>7} {'late':>7} {'schedule':>8} {'after kill m':>15} "
      f"{'whole run m':>15} {'hand-over':>10}")
totals = collections.Counter()
for d in devices:
    j = json.load(open(f"{out}/{d}.json"))
    r, link = j["runs"][0], j["link"]
    steps = len(rows[d])
    ak = acked_before(d, kill_t)
    ad = acked_before(d, drain_t)
    in_db = db.get(d, 0)
    if mode == "fleet" and in_db < ak + 1:
        ok = False
        print(f"  {d}: {ak + 1} steps acknowledged before the kill, {in_db} in the database")
    # Sessions on the killed (drained) server were restored by a survivor.
    rk = rd = "-"
    # A spatial or SE(3) session's resume on the server after the drain (Session::Attach):
    # what the drained server handed over kept (its device had the last summary sent),
    # kept with the lost ones sent again ("resent N"), or discarded.
    decision = "-"
    on_victim = moved(d, victim)
    if on_victim:
        survivors = [s for s in ("s1", "s2", "s3") if s != victim]
        got = sorted(sum((restores(s, d) for s in survivors), []))
        rk = got[0][1] if got else 0  # the first server the device reached after the kill
        if rk < ak + 1:
            ok = False
        totals["acked_kill"] += ak + 1
        totals["restored_kill"] += rk
    if moved(d, drained) and moved(d, last):
        got = restores(last, d)
        rd = got[-1][1] if got else 0
        if rd < ad + 1:
            ok = False
        totals["acked_drain"] += ad + 1
        totals["restored_drain"] += rd
        # What the drained server had built for the device and not sent, sent by the next.
        handed = re.findall(rf"restored device {re.escape(d)} \(.*?\): \d+ steps from .*, with "
                            rf"(\d+) messages its previous server had not sent",
                            open(f"{out}/{last}.err", errors="replace").read())
        totals["handed_over"] += int(handed[-1]) if handed else 0
        resumes = re.findall(rf"\] session {re.escape(d)}: resumed at step \d+: (.*)",
                             open(f"{out}/{last}.err", errors="replace").read())
        if resumes:
            again = re.search(r"the (\d+) sent after it go again", resumes[-1])
            decision = (f"resent {again.group(1)}" if again else
                        "discarded" if "discarded" in resumes[-1] else "kept")
    poses, edges = set(), collections.Counter()
    for line in open(datasets[d]):
        f = line.split()
        if f and f[0].startswith("VERTEX"):
            poses.add(int(f[1]))
        elif f and f[0].startswith("EDGE"):
            poses.update((int(f[1]), int(f[2])))
            edges[(int(f[1]), int(f[2]))] += 1
    path = f"{out}/export/{d}.g2o"
    got_poses, got_edges = set(), collections.Counter()
    if os.path.exists(path):
        for line in open(path):
            f = line.split()
            if f and f[0].startswith("VERTEX"):
                got_poses.add(int(f[1]))
            elif f and f[0].startswith("EDGE"):
                got_edges[(int(f[1]), int(f[2]))] += 1
    answered = r["steps_answered"]
    # Accuracy after the failover: the mean translation error over the steps from the
    # kill to the end, against the undisturbed run's over the same steps; within 10%
    # (1 cm of slack for errors of a few cm).
    first = next((i for i, row in enumerate(rows[d]) if float(row["unix_time_s"]) >= kill_t),
                 len(rows[d]))
    def mean_error(series, start):
        errors = [float(row["translation_error_m"]) for row in series[start:]]
        return sum(errors) / max(1, len(errors))
    error = mean_error(rows[d], first)
    base = mean_error(base_rows[d], first)
    whole, base_whole = mean_error(rows[d], 0), mean_error(base_rows[d], 0)
    # The outage: steps taken offline after the first connection; the summaries' lag.
    online = [row["connected"] == "1" for row in rows[d]]
    offline = sum(1 for i in range(online.index(True) if True in online else 0, steps)
                  if not online[i])
    lag = max((i - int(row["last_summary_step"]) for i, row in enumerate(rows[d][first:], first)),
              default=0)
    base_lag = max((i - int(row["last_summary_step"])
                    for i, row in enumerate(base_rows[d][first:], first)), default=0)
    # A session restored on another server must not count as held a separator the
    # device has dropped (missing separator; Server::DeviceResumed). A temporal SE(2)
    # session may send a replayed summary older than the device's last (stale: refused
    # harmlessly, counted late); a spatial or SE(3) one waits for the device.
    reasons = r.get("rejection_reasons", {})
    failover_rejections = {k: v for k, v in reasons.items() if k == "missing separator"}
    totals["rejected"] += sum(reasons.values())
    if reasons:
        print(f"  {d}: summaries rejected: {reasons}")
    if mode == "fleet" and failover_rejections:
        ok = False
    within = error <= max(1.10 * base, base + 0.01)
    totals["accuracy_within"] += within
    # Every device is compared: the reference ran at the same time, under the same load,
    # and the summaries' hold ties each to a step, not to the clock. Reported: the steps
    # taken more than a step period late (a loaded machine), and the steps from the kill
    # on whose newest summary differs between the two runs (the failover's outages and
    # the hand-over, or a cycle later than the hold here or there).
    def late(series):
        return sum(float(row["time_s"]) - i * 0.02 > 0.02 for i, row in enumerate(series))
    lates = f"{late(rows[d])}/{late(base_rows[d])}"
    schedule = sum(a["last_summary_step"] != b["last_summary_step"]
                   for a, b in zip(rows[d][first:], base_rows[d][first:]))
    if not within and strict and mode == "fleet":
        ok = False
        print(f"  {d}: FAIL: mean error after the kill {error:.3f} m against {base:.3f} m "
              f"undisturbed over the same steps: more than 10% (and 1 cm) worse "
              f"(STRICT_ACCURACY=0 reports it only)")
    totals["offline"] += offline
    print(f"{d:>8} {ak + 1:>10} {in_db:>6} {rk:>9} {ad + 1:>11} {rd:>9} {steps:>6} {answered:>8} "
          f"{link['durable_through'] + 1:>8} {len(got_poses):>5}/{len(poses):<5} "
          f"{sum(got_edges.values()):>5}/{sum(edges.values()):<5} {offline:>7} "
          f"{lag:>3}/{base_lag:<3} {lates:>7} {schedule:>8} {error:>7.3f}/{base:<7.3f} "
          f"{whole:>7.3f}/{base_whole:<7.3f} "
          f"{decision:>10}")
    if (answered != steps or link["history_truncated"] or link["durable_through"] != steps - 1
            or got_poses != poses or got_edges != edges):
        ok = False
print(f"accuracy after the kill within 10% of the undisturbed run over the same steps: "
      f"{totals['accuracy_within']} of {len(devices)} devices; {totals['offline']} steps "
      f"taken offline in all (lag: the most steps a device's newest summary was behind, "
      f"fleet/undisturbed; late: steps taken a step period late, fleet/undisturbed; "
      f"schedule: steps from the kill whose newest summary differs; errors "
      f"fleet/undisturbed); {totals['rejected']} summaries rejected")
print(f"kill: {totals['acked_kill']} steps acknowledged by the killed server's sessions, "
      f"{totals['restored_kill']} restored after it; drain: {totals['acked_drain']} acknowledged, "
      f"{totals['restored_drain']} restored, {totals['handed_over']} summaries and packages "
      f"the drained server had not sent handed over; "
      f"{'no acknowledged step lost' if ok else 'FAILED'}")
if mode == "fleet":
    import hashlib
    maps = {l.split()[0]: l.split()[1:] for l in open(f"{out}/db_maps.txt") if l.strip()}
    for d in devices:
        files = [hashlib.md5(open(f"{out}/export/{d}.{e}", "rb").read()).hexdigest()
                 for e in ("g2o", "map")]
        if maps.get(d) != files:
            ok = False
            print(f"  {d}: the map in csslam_maps is not the exported files' ({maps.get(d)} vs {files})")
    left = open(f"{out}/db_at_end.txt").read().strip()
    print(f"database at the end: {left} session logs (every device said goodbye), "
          f"{len(maps)} maps in csslam_maps, each the same as its exported files"
          + ("" if all(maps.get(d) for d in devices) else ": NOT"))
    if left != "0":
        ok = False
if mode == "list":
    print("(MODE=list: for comparison, not checked)")
    sys.exit(0)
sys.exit(0 if ok else 1)
EOF

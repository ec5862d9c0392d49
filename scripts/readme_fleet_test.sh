#!/usr/bin/env bash
# Runs README's "Deploying a fleet" block as a new operator types it (ctest
# readme_fleet; readme_examples_test leaves that block to this script): as root, from a
# clean state, in a scratch directory holding only `build` (BUILD, default build/) and
# `deploy`. The block itself, line for line: PostgreSQL in /var/tmp/csslam-db on port
# 5433, three servers on 50061-50063, HAProxy with TLS on 50051, one device, the drain of
# a server, then everything stopped. Checked afterwards: the device answered every step,
# over TLS, durable through its last; its map (out/maps/d1.g2o) holds every pose of
# M3500; the drained server stopped cleanly; every process of the block has exited.
# Needs root (PostgreSQL runs as user postgres, as the block says), those ports free and
# no /var/tmp/csslam-db (an operator's own trial is not touched: the test fails instead).
#   scripts/readme_fleet_test.sh [OUT=out/readme_fleet]
set -euo pipefail
cd "$(dirname "$0")/.."
src=$PWD
build=$(cd "${BUILD:-build}" && pwd)
out=${1:-out/readme_fleet}
[ "$(id -u)" -eq 0 ] || { echo "readme_fleet_test: FAIL: the README's block runs as root"; exit 1; }
[ ! -e /var/tmp/csslam-db ] ||
  { echo "readme_fleet_test: FAIL: /var/tmp/csslam-db exists (a trial of the README's; not touched)"; exit 1; }
for port in 5433 50051 50061 50062 50063; do
  if python3 -c "import socket, sys; socket.create_connection(('127.0.0.1', $port), 0.2)" 2>/dev/null; then
    echo "readme_fleet_test: FAIL: port $port is in use (the README's block needs it)"; exit 1
  fi
done
rm -rf "$out"
mkdir -p "$out"
out=$(cd "$out" && pwd)
ln -s "$build" "$out/build"
ln -s "$src/deploy" "$out/deploy"
python3 - "$src/README.md" "$out/block.sh" <<'PY'
import re, sys
readme = open(sys.argv[1]).read()
blocks = [b for b in re.findall(r"```[a-z]*\n(.*?)```", readme, re.S) if b.startswith("# fleet")]
if len(blocks) != 1:
    sys.exit(f"readme_fleet_test: {len(blocks)} '# fleet' blocks in README.md, expected 1")
# The device's summary on stdout, its JSON for the checks.
block = blocks[0].replace("--config=temporal+s+lc\n",
                          "--config=temporal+s+lc --progress=false --output_json=out/d1.json\n", 1)
if block == blocks[0]:
    sys.exit("readme_fleet_test: the block's device line (--config=temporal+s+lc) is not there")
open(sys.argv[2], "w").write("set -e\n" + block)
PY
cleanup() {
  for f in "$out"/out/*.pid; do [ -e "$f" ] && kill -KILL "$(cat "$f")" 2>/dev/null || true; done
  if [ -e /var/tmp/csslam-db/data/postmaster.pid ]; then
    (cd / && runuser -u postgres -- /usr/lib/postgresql/15/bin/pg_ctl -D /var/tmp/csslam-db/data \
       -m immediate -w stop > /dev/null 2>&1) || true
  fi
  rm -rf /var/tmp/csslam-db
}
trap cleanup EXIT
(cd "$out" && bash block.sh > block.out 2> block.err) ||
  { echo "readme_fleet_test: FAIL: the block exited with status $?"; tail -n 30 "$out/block.err"; exit 1; }
# Every process the block started has exited (the drained server after --drain_s).
for _ in $(seq 1 200); do
  alive=0
  for f in "$out"/out/*.pid; do kill -0 "$(cat "$f")" 2>/dev/null && alive=1; done
  [ $alive = 0 ] && break
  sleep 0.1
done
[ $alive = 0 ] || { echo "readme_fleet_test: FAIL: a process of the block did not exit"; exit 1; }
grep -q "csslam_server: stopped" "$out/out/server_50061.log" ||
  { echo "readme_fleet_test: FAIL: the drained server did not stop cleanly"; tail "$out/out/server_50061.log"; exit 1; }
python3 - "$out" "$src/datasets/data/manhattan.g2o" <<'PY'
import json, sys
out, dataset = sys.argv[1:]
j = json.load(open(f"{out}/out/d1.json"))
run, link = j["runs"][0], j["link"]
steps = run["steps_answered"]
poses = set()  # M3500's file has edges only: its poses are their ends
for line in open(dataset):
    f = line.split()
    if f and f[0].startswith("VERTEX"):
        poses.add(f[1])
    elif f and f[0].startswith("EDGE"):
        poses.update(f[1:3])
got = {l.split()[1] for l in open(f"{out}/out/maps/d1.g2o") if l.startswith("VERTEX")}
print(f"readme_fleet_test: d1 answered {steps} steps, {link['connections']} connection(s) "
      f"through TLS, durable through {link['durable_through']}, {link['summaries_applied']} "
      f"summaries applied; its map holds {len(got)} of {len(poses)} poses")
ok = (steps == 350 and link["connections"] >= 1 and link["durable_through"] == steps - 1
      and got == poses and link["summaries_applied"] > 0)
sys.exit(0 if ok else "readme_fleet_test: FAIL")
PY
echo "readme_fleet_test: passed"

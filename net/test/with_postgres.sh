#!/usr/bin/env bash
# with_postgres.sh COMMAND [ARG...]: runs COMMAND against a temporary PostgreSQL
# cluster of its own (initdb + pg_ctl, on a Unix socket in a fresh directory: no port
# to collide on), then stops and deletes it. COMMAND sees
#   CSSLAM_PG_URI   a libpq URI of the cluster's database "postgres" (user csslam)
#   CSSLAM_PG_DIR   the cluster's directory (its log: $CSSLAM_PG_DIR/postgres.log)
# PostgreSQL refuses to run as root: as root (CI), the cluster runs as user nobody.
# The PostgreSQL binaries are required (scripts/setup.sh installs them): without them
# this fails, it does not skip.
set -euo pipefail

PG_BIN=${PG_BIN:-$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)}
for tool in initdb pg_ctl postgres; do
  if [ -z "$PG_BIN" ] || [ ! -x "$PG_BIN/$tool" ]; then
    echo "with_postgres: no PostgreSQL $tool (looked in ${PG_BIN:-/usr/lib/postgresql/*/bin}):" \
         "run scripts/setup.sh (package postgresql)" >&2
    exit 1
  fi
done

dir=$(mktemp -d /tmp/csslam_pg.XXXXXX)
chmod 755 "$dir"
as=()
if [ "$(id -u)" -eq 0 ]; then
  chown nobody "$dir"
  as=(runuser -u nobody --)
fi
stop() {
  (cd "$dir" && "${as[@]}" "$PG_BIN/pg_ctl" -D "$dir/data" -m immediate -w stop >/dev/null 2>&1) || true
  rm -rf "$dir"
}
trap stop EXIT

cd "$dir"
if ! "${as[@]}" "$PG_BIN/initdb" -D "$dir/data" -U csslam --auth=trust -E UTF8 \
     > "$dir/initdb.log" 2>&1; then
  echo "with_postgres: initdb failed:" >&2
  cat "$dir/initdb.log" >&2
  exit 1
fi
# No TCP: a socket in $dir only. fsync stays on: the figures measure real commits.
if ! "${as[@]}" "$PG_BIN/pg_ctl" -D "$dir/data" -l "$dir/postgres.log" -w -t 60 \
     -o "-c listen_addresses='' -c unix_socket_directories='$dir' -c max_connections=200" \
     start > /dev/null; then
  echo "with_postgres: the cluster did not start:" >&2
  cat "$dir/postgres.log" >&2
  exit 1
fi
cd - > /dev/null
export CSSLAM_PG_URI="postgresql:///postgres?host=$dir&user=csslam"
export CSSLAM_PG_DIR="$dir"
export CSSLAM_PG_BIN="$PG_BIN"
set +e
"$@"
code=$?
set -e
exit $code

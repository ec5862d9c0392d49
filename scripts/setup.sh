#!/usr/bin/env bash
# Installs the Debian 12 packages csslam builds and runs with. Idempotent: apt-get
# skips what is already installed. Run as root (or through sudo).
set -euo pipefail

packages=(
  build-essential cmake pkg-config
  libceres-dev        # nonlinear least squares, manifolds (Ceres 2.1)
  libeigen3-dev       # dense linear algebra
  libsuitesparse-dev  # CHOLMOD for the server's sparse marginals
  libopenblas-pthread-dev  # BLAS and LAPACK (dpotrf, dsyevd): OpenBLAS, linked in ATLAS' place; the pthread build because the serial one has no locks (concurrent calls corrupt results); csslam sets it to one thread
  libgflags-dev       # command-line flags (apps only)
  nlohmann-json3-dev  # the tools' JSON outputs (apps only)
  libgoogle-glog-dev  # logging and CHECKs
  libgtest-dev libgmock-dev  # unit tests
  libbenchmark-dev    # Google Benchmark targets under bench/
  zlib1g-dev          # CRC-32 of the server's write-ahead log records (net/step_log)
  libgrpc++-dev protobuf-compiler-grpc  # gRPC link of csslam_server/csslam_device (net/)
  libprotobuf-dev protobuf-compiler     # its message schema, net/proto/csslam.proto
  libssl-dev          # libcrypto: SHA-256 and constant-time compare of device tokens (net/admission)
  openssl             # the TLS process test makes its self-signed certificate with it
  libpq-dev           # libpq: csslam_server's session logs in PostgreSQL (--wal=postgresql://, net/postgres_step_log)
  postgresql          # the PostgreSQL server: the fleet's log database; tests start a temporary cluster (initdb/pg_ctl)
  haproxy             # the load balancer in front of a fleet of servers (deploy/haproxy.cfg; scripts/fleet_test.sh)
  python3-matplotlib  # plots (system python3)
  clang libclang-rt-14-dev  # libFuzzer + ASan/UBSan runtimes of scripts/fuzz.sh (fuzz/)
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO=sudo
echo "setup: installing ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"

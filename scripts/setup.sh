#!/usr/bin/env bash
# Installs the Debian packages vtdyn needs (only those missing), then configures and builds
# build/ (Release, portable flags). Usage: scripts/setup.sh [--peers] [--fuzz] [--mpi] [extra cmake arguments]
# --peers also installs MuJoCo, Bullet and Simbody (Debian's libmujoco-dev, libbullet-dev,
# libsimbody-dev), which only the peer benchmarks (bench/bench_peer_*) use.
# --fuzz also installs clang, its runtime (libFuzzer, sanitizers) and LLVM's OpenMP, which the fuzz
# targets (scripts/fuzz.sh) and scripts/tsan.sh use.
# --mpi also installs Open MPI (libopenmpi-dev, openmpi-bin), for vtdyn_mpi and `mpirun vtdyn sweep`
# (docs/sweep.md); without it the build has MPI only where Open MPI is already there.
set -euo pipefail
cd "$(dirname "$0")/.."

PKGS="gcc make cmake pkg-config libhwloc-dev libopenblas-dev liblapacke-dev libcmocka-dev libcjson-dev
      libsundials-dev libxml2-dev gnuplot-nox valgrind"
while [ $# -gt 0 ]; do
  case "$1" in
    --peers) PKGS="$PKGS g++ libmujoco-dev libbullet-dev libsimbody-dev" ;;
    --fuzz) PKGS="$PKGS clang libclang-rt-14-dev libomp-14-dev" ;;
    --mpi) PKGS="$PKGS libopenmpi-dev openmpi-bin" ;;
    *) break ;;
  esac
  shift
done
missing=""
for p in $PKGS; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  echo "setup: installing$missing" >&2
  SUDO=""
  [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null
fi

JOBS=$(nproc 2>/dev/null || echo 2)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
cmake --build build -j "$JOBS" >/dev/null
echo "setup: built build/vtdyn and build/libvtdyn.so" >&2

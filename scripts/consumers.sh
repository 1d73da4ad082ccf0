#!/usr/bin/env bash
# Installs build/ into a temporary prefix, builds the consumer examples against it with
# find_package (CMake) and with pkg-config (make), runs them, and checks that the shared library
# exports only vt_ symbols.
set -euo pipefail
cd "$(dirname "$0")/.."
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
cmake --install build --prefix "$T/prefix" >/dev/null
LIB=$(ls "$T"/prefix/lib*/libvtdyn.so.* | head -n 1)
bad=$(nm -D --defined-only "$LIB" | awk '{print $3}' | grep -vE '^(vt_|_init$|_fini$|__bss_start$|_edata$|_end$)' || true)
if [ -n "$bad" ]; then echo "consumers: libvtdyn.so exports non-vt_ symbols:" >&2; echo "$bad" >&2; exit 1; fi
echo "consumers: $(nm -D --defined-only "$LIB" | grep -c ' vt_') exported symbols, all vt_; SONAME $(objdump -p "$LIB" | awk '/SONAME/{print $2}')"
cmake -S examples/consumer -B "$T/cmake-consumer" -DCMAKE_PREFIX_PATH="$T/prefix" >/dev/null
cmake --build "$T/cmake-consumer" >/dev/null
export LD_LIBRARY_PATH="$(dirname "$LIB")"
"$T/cmake-consumer/embed" | tail -n 1
"$T/cmake-consumer/urdf_arm" data/urdf/ur5_robot.urdf 2>/dev/null | head -n 2
"$T/cmake-consumer/host_sim" data/urdf/solo12.urdf # exits 1 when its energy balance or inverse dynamics fail
if [ -x "$T/cmake-consumer/sweep_host" ] && command -v mpirun >/dev/null; then
  # a host MPI code: the sweep on a sub-communicator of its own (examples/sweep_host.c)
  mpirun --oversubscribe --allow-run-as-root -np 3 "$T/cmake-consumer/sweep_host" data/reference/tree-free-base-n20.json \
    data/sweep/tree-free-base-n20.cases.jsonl "$T/sweep.csv"
fi
cp -r examples "$T/ex"
PKG_CONFIG_PATH="$(dirname "$LIB")/pkgconfig" make -s -C "$T/ex/consumer" >/dev/null
"$T/ex/consumer/embed_pc" | tail -n 1
"$T/ex/consumer/urdf_arm_pc" data/urdf/panda.urdf 2>/dev/null | head -n 2
"$T/ex/consumer/host_sim_pc" data/urdf/solo12.urdf 0.2 | tail -n 1
echo "consumers: find_package and pkg-config builds ran"

#!/usr/bin/env bash
# ThreadSanitizer on the parallel tests: clang, LLVM's libomp and its Archer tool (libgomp is not
# instrumented, so gcc's OpenMP cannot be checked this way). Not part of CI (it needs clang and
# libomp-14-dev); see the note on issue 5 for what it reports.
set -euo pipefail
cd "$(dirname "$0")/.."
dpkg-query -W -f='${Status}' libomp-14-dev 2>/dev/null | grep -q "install ok installed" || \
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq clang libomp-14-dev >/dev/null; }
CC=clang cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVTDYN_BENCH=OFF \
  -DCMAKE_C_FLAGS="-fsanitize=thread -g" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" \
  -DOpenMP_C_FLAGS="-fopenmp=libomp" -DOpenMP_C_LIB_NAMES=omp \
  -DOpenMP_omp_LIBRARY=/usr/lib/llvm-14/lib/libomp.so >/dev/null
cmake --build build-tsan -j "$(nproc)" --target test_parallel >/dev/null
OMP_TOOL_LIBRARIES=/usr/lib/llvm-14/lib/libarcher.so TSAN_OPTIONS="ignore_noninstrumented_modules=1" \
  OMP_WAIT_POLICY=passive ./build-tsan/tests/test_parallel 2>&1 | tee build-tsan/tsan.log | tail -3
echo "reports by location (the engine's own data would show the stage files' lines (kinematics.c, articulated.c, loops.c)):"
grep -A1 "^  Write\|^  Previous\|^  Read" build-tsan/tsan.log | grep "#0" | sed 's/(test_parallel.*//' | sort | uniq -c

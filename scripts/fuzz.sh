#!/usr/bin/env bash
# libFuzzer on vtdyn's loaders (fuzz/): build the instrumented targets with clang, then
#   scripts/fuzz.sh TARGET SECONDS [libFuzzer options]   fuzz one target (scene, urdf, state, cli)
#   scripts/fuzz.sh --smoke SECONDS                      every target for SECONDS each, after
#                                                        replaying fuzz/regressions (what CI runs)
#   scripts/fuzz.sh --replay                             the regressions alone
# New inputs go to build-fuzz/corpus/TARGET; a crash, leak or timeout (over 1 s) stops the run and
# leaves its input in build-fuzz/artifacts/: add it to fuzz/regressions/TARGET/ with the fix.
# Needs clang, libclang-rt and libomp (scripts/setup.sh --fuzz installs them).
set -euo pipefail
cd "$(dirname "$0")/.."
JOBS=$(nproc 2>/dev/null || echo 2)
LIBOMP=$(ls /usr/lib/llvm-*/lib/libomp.so 2>/dev/null | sort -V | tail -n 1)
[ -n "$LIBOMP" ] && command -v clang >/dev/null || { echo "fuzz: needs clang and libomp (scripts/setup.sh --fuzz)" >&2; exit 2; }
if [ ! -f build-fuzz/CMakeCache.txt ]; then
  CC=clang cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVTDYN_FUZZ=ON -DVTDYN_TESTS=OFF -DVTDYN_BENCH=OFF \
    -DOpenMP_C_FLAGS="-fopenmp=libomp" -DOpenMP_C_LIB_NAMES=omp -DOpenMP_omp_LIBRARY="$LIBOMP" >/dev/null
fi
cmake --build build-fuzz -j "$JOBS" --target fuzz_scene fuzz_urdf fuzz_state fuzz_cli >/dev/null
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 OMP_WAIT_POLICY=passive
targets="scene urdf state cli"
replay() {
  for t in $targets; do
    n=$(find fuzz/regressions/$t -type f | wc -l)
    [ "$n" -gt 0 ] || continue
    # libFuzzer runs each file given once and fails on any crash, leak or sanitizer report
    build-fuzz/fuzz/fuzz_$t -timeout=1 -rss_limit_mb=2048 -close_fd_mask=1 $(find fuzz/regressions/$t -type f | sort) > build-fuzz/replay-$t.log 2>&1 \
      || { tail -n 30 build-fuzz/replay-$t.log >&2; echo "fuzz: a regression input of $t fails" >&2; exit 1; }
    echo "fuzz: $t: $n regression inputs replayed, clean"
  done
}
run() { # TARGET SECONDS [options]
  local t=$1 sec=$2
  shift 2
  mkdir -p build-fuzz/corpus/$t build-fuzz/artifacts
  local start=$SECONDS
  local quiet=""
  [ "$t" != cli ] || quiet=-close_fd_mask=3 # the help and messages the parser prints
  build-fuzz/fuzz/fuzz_$t -max_total_time="$sec" -timeout=1 -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 \
    -dict=fuzz/dict/$t.dict -artifact_prefix=build-fuzz/artifacts/$t- $quiet "$@" \
    build-fuzz/corpus/$t fuzz/corpus/$t fuzz/regressions/$t > build-fuzz/fuzz-$t.log 2>&1 \
    || { tail -n 40 build-fuzz/fuzz-$t.log >&2; echo "fuzz: $t found a failure (build-fuzz/artifacts/)" >&2; exit 1; }
  local execs=$(awk '/stat::number_of_executed_units/ {print $2}' build-fuzz/fuzz-$t.log)
  echo "fuzz: $t: $execs executions in $((SECONDS - start)) s, no crash, leak, timeout or sanitizer report"
}
case "${1:-}" in
  --replay) replay ;;
  --smoke) replay; for t in $targets; do run $t "${2:-60}"; done ;;
  scene|urdf|state|cli) t=$1; sec=${2:-60}; shift 2 || shift $#; run $t "$sec" "$@" ;;
  *) echo "usage: scripts/fuzz.sh TARGET SECONDS [options] | --smoke SECONDS | --replay (TARGET: $targets)" >&2; exit 2 ;;
esac

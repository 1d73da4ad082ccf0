#!/usr/bin/env bash
# The whole test suite: set-up and Release build, every test under ctest (with the thread-count
# matrix; sweeps under mpirun), the same suite under AddressSanitizer + UndefinedBehaviorSanitizer, a build without modal
# kernels, the installed consumers, valgrind, a fuzzing smoke run, and a fresh clone on its own.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --fuzz --mpi -DVTDYN_MPI=ON
JOBS=$(nproc 2>/dev/null || echo 2)
echo "== tests (Release)"
ctest --test-dir build --output-on-failure -j "$JOBS"
echo "== tests (ASan + UBSan; each program once, the thread-count matrix ran above)"
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVTDYN_SANITIZE=ON -DVTDYN_BENCH=OFF >/dev/null
cmake --build build-asan -j "$JOBS" >/dev/null
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build-asan --output-on-failure -j "$JOBS" -E '_threads[0-9]+$'
echo "== ThreadSanitizer (gcc's libtsan): 8 host threads, each with its own data on one model"
cmake -S . -B build-tsan-host -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVTDYN_BENCH=OFF -DCMAKE_C_FLAGS="-fsanitize=thread -g" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" >/dev/null
cmake --build build-tsan-host -j "$JOBS" --target test_host_threads >/dev/null
TSAN_OPTIONS=halt_on_error=1 OMP_WAIT_POLICY=passive ./build-tsan-host/tests/test_host_threads > build-tsan-host/tsan.log 2>&1 \
  || { cat build-tsan-host/tsan.log >&2; echo "ThreadSanitizer: a report on the host threads" >&2; exit 1; }
# the control: a race planted in the test's own callback must be reported, or the check proves nothing
if TSAN_OPTIONS=halt_on_error=1 VTDYN_TSAN_CONTROL=1 ./build-tsan-host/tests/test_host_threads > build-tsan-host/control.log 2>&1 \
   || ! grep -q "data race" build-tsan-host/control.log; then
  echo "ThreadSanitizer: the planted race was not reported" >&2; exit 1
fi
echo "ThreadSanitizer: clean (and the planted race in the control run was reported)"
echo "== built without the modal kernels (-DVTDYN_MODAL=OFF): rigid scenes give the same bits, modal ones a clear refusal"
cmake -S . -B build-nomodal -DCMAKE_BUILD_TYPE=Release -DVTDYN_MODAL=OFF -DVTDYN_TESTS=OFF -DVTDYN_BENCH=OFF >/dev/null
cmake --build build-nomodal -j "$JOBS" --target vtdyn_cli >/dev/null
for s in tree-all-joint-types-n12 tree-free-base-n20 loop-chain8-weld; do
  cmp <(./build/vtdyn accel data/reference/$s.json) <(./build-nomodal/vtdyn accel data/reference/$s.json) \
    || { echo "VTDYN_MODAL=OFF: $s differs" >&2; exit 1; }
done
if ./build-nomodal/vtdyn accel data/reference/flex-mixed-n06.json > /dev/null 2>&1; then
  echo "VTDYN_MODAL=OFF: a modal scene was not refused" >&2; exit 1
fi
echo "== install, consumers (find_package, pkg-config), exported symbols"
bash scripts/consumers.sh
echo "== valgrind (memcheck: no errors, no definite leaks) on a few programs and the CLI"
VG="valgrind --error-exitcode=9 --leak-check=full --errors-for-leak-kinds=definite -q"
export OMP_WAIT_POLICY=passive
for t in test_analytic test_reference_scenes test_api test_modal; do $VG ./build/tests/$t > /dev/null 2>&1 || { echo "valgrind: $t failed" >&2; exit 1; }; done
$VG ./build/vtdyn accel data/reference/loop-chain8-weld.json > /dev/null 2>&1 || { echo "valgrind: vtdyn accel failed" >&2; exit 1; }
$VG ./build/vtdyn accel data/urdf/panda.urdf --effect springs=off > /dev/null 2>&1 || { echo "valgrind: vtdyn accel (URDF) failed" >&2; exit 1; }
echo "valgrind: clean"
echo "== fuzzing smoke run: the regression inputs replayed, then each libFuzzer target for 60 s"
bash scripts/fuzz.sh --smoke 60
echo "== a fresh clone of HEAD in an empty directory, nothing beside it: build, the Release suite, install"
FRESH=$(mktemp -d)
trap 'rm -rf "$FRESH"' EXIT
git clone -q "$(pwd)" "$FRESH/vtdyn"
(
  cd "$FRESH/vtdyn"
  [ "$(ls -A "$FRESH")" = vtdyn ] || { echo "fresh clone: something sits beside it" >&2; exit 1; }
  cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build build -j "$JOBS" >/dev/null
  ctest --test-dir build --output-on-failure -j "$JOBS"
  cmake --install build --prefix "$FRESH/prefix" >/dev/null
  test -s "$FRESH/prefix/share/doc/vtdyn/model.md" && test -s "$FRESH/prefix/share/man/man1/vtdyn.1"
)
echo "fresh clone: built, tested and installed with nothing outside the repository"

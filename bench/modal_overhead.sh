#!/usr/bin/env bash
# What modal support costs a rigid scene: the same rigid scenes timed with the library built with the
# modal kernels (the default build, ./build) and without them (-DVTDYN_MODAL=OFF, ./build-nomodal),
# alternating the two binaries round by round so that the machine's drift hits both alike.
# Prints CSV (scene, round, ns per call with, without) and the ratio of medians per scene.
# Usage: bench/modal_overhead.sh [rounds]   (from the repository root; builds what is missing)
set -euo pipefail
rounds=${1:-9}
root=$(cd "$(dirname "$0")/.." && pwd)
with="$root/build/vtdyn"
without_dir="$root/build-nomodal"
if [ ! -x "$with" ]; then cmake -S "$root" -B "$root/build" -DCMAKE_BUILD_TYPE=Release >/dev/null && cmake --build "$root/build" -j2 --target vtdyn_cli >/dev/null; fi
cmake -S "$root" -B "$without_dir" -DCMAKE_BUILD_TYPE=Release -DVTDYN_MODAL=OFF -DVTDYN_TESTS=OFF -DVTDYN_BENCH=OFF >/dev/null
cmake --build "$without_dir" -j2 --target vtdyn_cli >/dev/null
without="$without_dir/vtdyn"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for s in "chain 1024 revolute" "random 1024 mixed" "binary 4096 revolute"; do
  set -- $s
  "$with" generate "$1" --n "$2" --joint "$3" --seed 1 > "$tmp/$1.json"
done
echo "scene,round,ns_with_modal,ns_without_modal"
for s in chain random binary; do
  for r in $(seq "$rounds"); do
    a=$("$with" bench "$tmp/$s.json" --threads 1 --min-time 0.3 | sed 's/.*"ns_per_call": \([0-9.]*\).*/\1/')
    b=$("$without" bench "$tmp/$s.json" --threads 1 --min-time 0.3 | sed 's/.*"ns_per_call": \([0-9.]*\).*/\1/')
    echo "$s,$r,$a,$b"
  done
done | tee "$tmp/out.csv"
echo
echo "scene,median_with,median_without,ratio_with_over_without"
for s in chain random binary; do
  grep "^$s," "$tmp/out.csv" | awk -F, '{print $3}' | sort -g > "$tmp/a"
  grep "^$s," "$tmp/out.csv" | awk -F, '{print $4}' | sort -g > "$tmp/b"
  ma=$(awk '{v[NR]=$1} END {print (NR%2) ? v[(NR+1)/2] : (v[NR/2]+v[NR/2+1])/2}' "$tmp/a")
  mb=$(awk '{v[NR]=$1} END {print (NR%2) ? v[(NR+1)/2] : (v[NR/2]+v[NR/2+1])/2}' "$tmp/b")
  awk -v s="$s" -v a="$ma" -v b="$mb" 'BEGIN {printf "%s,%.0f,%.0f,%.3f\n", s, a, b, a / b}'
done

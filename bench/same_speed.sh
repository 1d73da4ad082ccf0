#!/usr/bin/env bash
# Two builds of `vtdyn bench`, interleaved: for each case, ROUNDS rounds alternating the old and the
# new binary (which goes first alternates too), each round's figure the bench's median ns per call,
# each side's fastest round kept. Prints CSV: case, threads, old_ns, new_ns, new/old.
#   bench/same_speed.sh OLD_VTDYN NEW_VTDYN [ROUNDS (8)] [MIN_TIME (0.2)] [CASE_REGEX]
# Cases: chain, binary and random trees of 1024 and 65536 bodies (65536 at 1 thread and at the
# default threads), the URDF robots, a looped and a modal scene.
set -u
old=$1 new=$2 rounds=${3:-8} mt=${4:-0.2} only=${5:-}
here=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cases=()
for kind in chain binary random; do
    for n in 1024 65536; do
        "$new" generate $kind --n $n --seed 1 > "$work/$kind-$n.json"
        cases+=("$work/$kind-$n.json:1")
        [ $n -eq 65536 ] && cases+=("$work/$kind-$n.json:0")
    done
done
"$new" generate random --n 4096 --loops 8 --seed 2 > "$work/loops-4096.json"
"$new" generate chain --n 256 --flex 4 --seed 3 > "$work/modal-256.json"
cases+=("$work/loops-4096.json:1" "$work/modal-256.json:1")
for u in "$here"/data/urdf/*.urdf; do cases+=("$u:1"); done
ns() { # BIN SCENE THREADS: the median ns per call of one bench run
    local t=()
    [ "$3" != 0 ] && t=(--threads "$3")
    "$1" bench "$2" "${t[@]}" --min-time "$mt" 2>/dev/null | sed -n 's/.*"ns_per_call": *\([0-9.e+-]*\).*/\1/p'
}
lscpu | sed -n 's/^Model name: *//p' | sed 's/^/# cpu: /'
echo "case,threads,old_ns,new_ns,new_over_old"
worst=0
for c in "${cases[@]}"; do
    s=${c%:*} t=${c##*:}
    [ -n "$only" ] && ! [[ "$(basename "$s")" =~ $only ]] && continue
    bo="" bn=""
    for ((r = 0; r < rounds; r++)); do
        if [ $((r % 2)) -eq 0 ]; then a=$(ns "$old" "$s" "$t"); b=$(ns "$new" "$s" "$t")
        else b=$(ns "$new" "$s" "$t"); a=$(ns "$old" "$s" "$t"); fi
        bo=$(awk -v x="$a" -v y="$bo" 'BEGIN {print (y == "" || x < y) ? x : y}')
        bn=$(awk -v x="$b" -v y="$bn" 'BEGIN {print (y == "" || x < y) ? x : y}')
    done
    th=$t; [ "$t" = 0 ] && th=default
    awk -v c="$(basename "$s" .json)" -v t="$th" -v a="$bo" -v b="$bn" 'BEGIN {printf "%s,%s,%.1f,%.1f,%.4f\n", c, t, a, b, b / a}'
done

#!/usr/bin/env bash
# Byte-identical results from two builds: `vtdyn accel` on every reference scene, URDF robot and
# fuzz-corpus scene in the repository and on generated trees, loops and modal scenes, at 1, 2, 3,
# 4 and 8 threads (with a tiny task grain, so that the branch-parallel schedule really runs), and
# with effects switched off. For refactorings that must not change a bit (docs/design.md).
#   scripts/same_numbers.sh OLD_VTDYN NEW_VTDYN
# Exit 0 when every output is the same bytes; else the differing cases are listed.
set -u
old=$1 new=$2
here=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
scenes=()
for f in "$here"/data/reference/*.json "$here"/fuzz/corpus/scene/*.json; do
    case $f in *.ref.json) ;; *) scenes+=("$f") ;; esac
done
for f in "$here"/data/urdf/*.urdf "$here"/fuzz/corpus/urdf/*.urdf; do scenes+=("$f"); done
g=0
gen() { # KIND N [options]: a generated scene into the work folder
    g=$((g + 1))
    "$new" generate "$@" > "$work/gen$g.json" && scenes+=("$work/gen$g.json")
}
for kind in chain binary random comb; do
    for joint in revolute spherical prismatic mixed; do
        gen "$kind" --n 300 --joint "$joint" --seed 3
        gen "$kind" --n 300 --joint "$joint" --seed 5 --free-base --loops 3
    done
    gen "$kind" --n 60 --joint mixed --flex 2 --seed 7
    gen "$kind" --n 60 --joint revolute --flex 3 --loops 2 --seed 9
done
gen random --n 5000 --joint mixed --seed 11 --loops 4
n=0 bad=0 errs=0
run() { # LABEL ARGS...: both binaries, outputs and exit codes compared
    local label=$1; shift
    "$old" "$@" > "$work/a" 2>&1; local ra=$?
    "$new" "$@" > "$work/b" 2>&1; local rb=$?
    n=$((n + 1))
    [ $rb -ne 0 ] && errs=$((errs + 1))
    if [ $ra -ne $rb ] || ! cmp -s "$work/a" "$work/b"; then
        bad=$((bad + 1))
        echo "DIFFERS: $label (exit $ra vs $rb)"
    fi
}
for s in "${scenes[@]}"; do
    extra=()
    case $s in *.urdf) extra=(--floating-base) ;; esac
    for t in 1 2 3 4 8; do
        VTDYN_GRAIN=4 run "$(basename "$s") threads $t" accel "$s" --threads $t
    done
    VTDYN_GRAIN=4 run "$(basename "$s") ${extra[*]:-} threads 3" accel "$s" --threads 3 "${extra[@]}"
    for e in gravity velocity flex springs loops applied; do
        VTDYN_GRAIN=4 run "$(basename "$s") $e=off" accel "$s" --threads 2 --effect $e=off
    done
    run "$(basename "$s") default grain" accel "$s"
    run "$(basename "$s") reference" accel "$s" --reference
done
echo "same_numbers: $((n - bad)) of $n cases byte-identical ($errs of them an error, the same message from both)"
[ $bad -eq 0 ]

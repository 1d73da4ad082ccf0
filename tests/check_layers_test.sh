#!/usr/bin/env bash
# A test of the layer check itself (scripts/check_layers.sh): the library's objects pass it, and a
# deliberately added upward call, a call beside (same layer) and a file missing from the table each
# make it fail, naming the files.
#   tests/check_layers_test.sh CC OBJECT.o...
set -u
cc=$1; shift
objs=()
for a in "$@"; do IFS=';' read -r -a part <<< "$a"; objs+=("${part[@]}"); done
set -- "${objs[@]}"
here=$(cd "$(dirname "$0")/.." && pwd)
check=$here/scripts/check_layers.sh
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "check_layers_test: $*"; exit 1; }

"$check" "$@" > "$work/out" || { cat "$work/out"; fail "the library's own objects fail the check"; }

# stray calls, each in an object named after a library file (it counts as part of that file)
stray() { # NAME CALLEE: an object NAME.c.o whose one function calls CALLEE
    mkdir -p "$work/$1"
    printf 'void %s(void);\nvoid vt__stray_%s(void) { %s(); }\n' "$2" "$1" "$2" > "$work/$1/$1.c"
    "$cc" -c "$work/$1/$1.c" -o "$work/$1/$1.c.o" || fail "cannot compile the stray call"
}
expect_fail() { # PATTERN OBJECTS...: the check fails and says PATTERN
    local pat=$1; shift
    if "$check" "$@" > "$work/out"; then cat "$work/out"; fail "the check passed where it must fail ($pat)"; fi
    grep -q "$pat" "$work/out" || { cat "$work/out"; fail "the check failed without saying '$pat'"; }
}
stray modal vt__forward_impl     # modal (3) calling the pipeline (5): upward
expect_fail "modal.c (layer 3) calls forward.c (layer 5)" "$@" "$work/modal/modal.c.o"
stray kinematics vt__back_range  # step 1 calling step 2: beside
expect_fail "kinematics.c (layer 4) calls articulated.c (layer 4)" "$@" "$work/kinematics/kinematics.c.o"
stray data vt__loop_solve        # data.c calling a stage: what the design forbids
expect_fail "data.c (layer 2) calls loops.c (layer 4)" "$@" "$work/data/data.c.o"
stray newstage vt__fail          # a file the table does not place
expect_fail "newstage.c has no layer" "$@" "$work/newstage/newstage.c.o"
echo "check_layers_test: the check passes the library and catches an upward call, a call beside, a call from data.c into a stage and an unplaced file"

#!/usr/bin/env bash
# The layer check: every file of the library calls only files of lower layers (docs/design.md).
# The calls are read from the compiled objects, not the sources: for each object, nm's defined
# and undefined vt_ / vt__ symbols; a call is an undefined symbol of one object that another
# defines. The executor (exec.c) reaches the stages only through function pointers, which leave
# no symbol, so the one way up is the one the design allows.
#   scripts/check_layers.sh [--graph] OBJECT.o...
# Objects are named by their source (CMake's modal.c.o -> modal). Several objects with one name
# count as one file (the test of this check adds a stray call that way). Exit 1 on a call at the
# caller's own layer or above, or on an object the table does not place; --graph prints every
# file-to-file call with its layers.
set -u
graph=0
if [ "${1:-}" = "--graph" ]; then graph=1; shift; fi
[ $# -gt 0 ] || { echo "usage: check_layers.sh [--graph] OBJECT.o..." >&2; exit 2; }
# CMake hands $<TARGET_OBJECTS:...> to a test as one ;-separated argument
objs=()
for a in "$@"; do IFS=';' read -r -a part <<< "$a"; objs+=("${part[@]}"); done

# The layer table, lowest first. A new file needs a line here (the check fails until it has one).
layers() {
cat <<'EOF'
0 error       messages and the located error
0 strbuf      growable text
0 namemap     name -> index maps
0 hw          the machine: cores, L2, thread placement (hwloc)
0 integrators the integrators' public table (names)
0 nvec        the serial N_Vector's arithmetic for SUNDIALS, compiled here
1 readfile    reading a whole input file, within the limits
1 joints      joint types: names, coordinates, geometry, body validation
1 model       the compiled model's queries; workspace declarations
2 builder     describing a model
2 schedule    the branch-parallel schedule (data only)
2 exec        the executor: a stage's kernel over the schedule as OpenMP tasks
2 data        one instance: allocation and accessors
2 body_ops    S, U, D^-1 products of one body
3 modal       modal bodies' kernels (the stages dispatch to them)
4 forces      step 0, applied loads
4 kinematics  step 1
4 articulated steps 2 and 8
4 loops       steps 3-7
5 forward     the pipeline of a forward call
5 quantities  poses, energy, constraint errors, pivots for hosts
5 dynamics    inverse dynamics, mass matrix, H x, H^-1 y, Jacobians
5 reference   the dense O(n^3) method
5 topology    compiling a builder into a model
6 integrate   integrators and stabilisation
7 scene       scene files (cJSON)
7 urdf        URDF files (libxml2)
8 generate    generated scenes
8 cases       sweep case files
9 sweep       ensembles: cases run in blocks, the output through a journal
EOF
}

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
layers | awk '{print $2, $1}' > "$work/layer"
# one nm per kind for all objects (-A: each line starts with its object's path)
for o in "${objs[@]}"; do [ -r "$o" ] || { echo "check_layers: cannot read $o" >&2; exit 2; }; done
name='{f = $1; sub(/:.*$/, "", f); sub(/.*\//, "", f); sub(/\.o$/, "", f); sub(/\.c$/, "", f)}'
nm -A --defined-only "${objs[@]}" | awk "$name"' $2 ~ /^[TDBR]$/ && $3 ~ /^vt_/ {print f, $3}' > "$work/def" || exit 2
nm -A --undefined-only "${objs[@]}" | awk "$name"' $2 == "U" && $3 ~ /^vt_/ {print f, $3}' > "$work/und" || exit 2
awk 'FILENAME == ARGV[1] {layer[$1] = $2; next}
     FILENAME == ARGV[2] {files[$1] = 1; def[$2] = $1; next}
     {files[$1] = 1; if (($2 in def) && def[$2] != $1) calls[$1 " " def[$2]] = calls[$1 " " def[$2]] " " $2}
     END {
         bad = 0
         for (f in files)
             if (!(f in layer)) { printf "check_layers: %s.c has no layer in the table (scripts/check_layers.sh)\n", f; bad = 1 }
         n = 0
         for (c in calls) {
             split(c, ab, " "); a = ab[1]; b = ab[2]; n++
             if (!(a in layer) || !(b in layer)) continue
             if ('"$graph"') printf "%s (%d) -> %s (%d):%s\n", a, layer[a], b, layer[b], calls[c]
             if (layer[b] >= layer[a]) {
                 printf "check_layers: %s.c (layer %d) calls %s.c (layer %d), not below it:%s\n", a, layer[a], b, layer[b], calls[c]
                 bad = 1
             }
         }
         if (!bad) printf "check_layers: %d calls between %d files, all downwards\n", n, length(files)
         exit bad
     }' "$work/layer" "$work/def" "$work/und"

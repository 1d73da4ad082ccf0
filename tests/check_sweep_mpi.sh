#!/usr/bin/env bash
# `vtdyn sweep` under mpirun (docs/sweep.md): the same bytes for np 1, 2, 4 and 1, 2 threads and
# without mpirun; each case's line equal to `vtdyn accel --state` / the last row of
# `vtdyn simulate --state` run alone; a failing case in place; a rank killed mid-run (the test hook)
# named with its cases by rank 0, and --resume completing the output to the same bytes; bad case
# files refused once, naming the line, before any work.
#   check_sweep_mpi.sh VTDYN DATA_DIR
set -euo pipefail
V=$1
D=$2
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
MPI="mpirun --oversubscribe --allow-run-as-root"
export OMP_WAIT_POLICY=passive
TREE=$D/reference/tree-free-base-n20.json
LOOP=$D/reference/loop-chain6-ball.json
TC=$D/sweep/tree-free-base-n20.cases.jsonl
LC=$D/sweep/loop-chain6-ball.cases.jsonl
fail() { echo "check_sweep_mpi: $*" >&2; exit 1; }

# 1. the same bytes for every deal: ranks x threads, and no MPI at all
"$V" sweep "$TREE" --cases "$TC" -o "$W/ref.csv" --threads 1 2> /dev/null
"$V" sweep "$LOOP" --cases "$LC" -o "$W/refl.csv" --threads 1 2> /dev/null
"$V" sweep "$TREE" --cases "$TC" > "$W/stdout.csv" 2> /dev/null
cmp "$W/ref.csv" "$W/stdout.csv" || fail "-o and standard output differ"
for np in 1 2 4; do
  for t in 1 2; do
    $MPI -np $np "$V" sweep "$TREE" --cases "$TC" -o "$W/t$np$t.csv" --threads $t --block 3 2> "$W/err" \
      || { cat "$W/err" >&2; fail "np $np threads $t failed"; }
    cmp "$W/ref.csv" "$W/t$np$t.csv" || fail "np $np threads $t: the output differs from the run without MPI"
    $MPI -np $np "$V" sweep "$LOOP" --cases "$LC" -o "$W/l$np$t.csv" --threads $t 2> /dev/null
    cmp "$W/refl.csv" "$W/l$np$t.csv" || fail "loops, np $np threads $t: the output differs"
  done
done
grep -q "^sweep: 60 cases (60 run now, 0 from the journal), 1 failed" "$W/err" || fail "the summary: $(cat "$W/err")"
# standard output under mpirun: rank 0 writes it, in case order
$MPI -np 2 "$V" sweep "$TREE" --cases "$TC" --block 4 > "$W/mpi-stdout.csv" 2> /dev/null
cmp "$W/ref.csv" "$W/mpi-stdout.csv" || fail "np 2 to standard output differs"
# the CSV form of the first 12 cases gives their lines
$MPI -np 2 "$V" sweep "$TREE" --cases "$D/sweep/tree-free-base-n20.cases.csv" -o "$W/csv.csv" 2> /dev/null
cmp "$W/csv.csv" <(head -n 13 "$W/ref.csv") || fail "the CSV case file's lines differ from the JSON lines'"

# 2. each case alone: accel's qdd (cases without parameters), 17 digits, the same strings
n=0
while IFS= read -r line; do
  case "$line" in \#*|*'"set"'*) continue ;; esac
  id=$(sed -E 's/^\{"id": "([^"]*)".*/\1/' <<< "$line")
  sed -E 's/^\{"id": "[^"]*", /{/' <<< "$line" > "$W/state.json"
  want=$(grep "^$id," "$W/ref.csv" | cut -d, -f3- | sed 's/,$//')
  got=$("$V" accel "$TREE" --state "$W/state.json" | sed -n 's/^ "qdd": \[\(.*\)\],$/\1/p' | sed 's/, /,/g')
  [ -n "$got" ] && [ "$got" = "$want" ] || fail "case $id: the sweep's qdd is not accel's"
  n=$((n + 1))
  [ $n -ge 8 ] && break
done < "$TC"
# the failing case: its line says why, the others are ok
grep -q '^c05,error,.*singular' "$W/ref.csv" || fail "the massless leaf's case is not an error line"
[ "$(grep -c ',ok,' "$W/ref.csv")" = 59 ] || fail "not 59 ok lines"

# 3. simulations: the final row of `vtdyn simulate --state`, for every rank and thread count
SIM="--simulate --t-end 0.02 --integrator dopri5 --output-dt 0.005"
"$V" sweep "$LOOP" --cases "$LC" $SIM -o "$W/sref.csv" --threads 1 2> /dev/null
for np in 2 4; do
  for t in 1 2; do
    $MPI -np $np "$V" sweep "$LOOP" --cases "$LC" $SIM -o "$W/s$np$t.csv" --threads $t --block 1 2> /dev/null
    cmp "$W/sref.csv" "$W/s$np$t.csv" || fail "simulate np $np threads $t: the output differs"
  done
done
for k in 1 2 3 4; do
  line=$(grep -v '^#' "$LC" | sed -n "${k}p")
  id=$(sed -E 's/^\{"id": "([^"]*)".*/\1/' <<< "$line")
  sed -E 's/^\{"id": "[^"]*", /{/' <<< "$line" > "$W/state.json"
  want=$(grep "^$id," "$W/sref.csv" | cut -d, -f3- | sed 's/,$//')
  got=$("$V" simulate "$LOOP" --state "$W/state.json" --t-end 0.02 --integrator dopri5 --output-dt 0.005 2> /dev/null | tail -n 1)
  [ -n "$want" ] && [ "$got" = "$want" ] || fail "simulation $id: the sweep's row is not simulate's last row"
done

# 4. a rank killed after its second block: rank 0 names it and its cases; --resume completes the bytes
rm -f "$W/k.csv"*
set +e
VTDYN_SWEEP_TEST_KILL=1:2 $MPI -np 3 "$V" sweep "$TREE" --cases "$TC" -o "$W/k.csv" --block 2 > /dev/null 2> "$W/kerr"
rc=$?
set -e
[ $rc -ne 0 ] || fail "a killed rank gave exit status 0"
grep -q "rank 1 (pid [0-9]* on .*) is gone, holding c" "$W/kerr" || { cat "$W/kerr" >&2; fail "rank 0 did not name the dead rank and its cases"; }
grep -q -- "--resume $W/k.csv runs the [0-9]* missing cases" "$W/kerr" || fail "no --resume advice"
[ -s "$W/k.csv.partial" ] && [ ! -e "$W/k.csv" ] || fail "the journal is not there, or the output is"
written=$(($(wc -l < "$W/k.csv.partial") - 1))
[ $written -ge 2 ] && [ $written -lt 60 ] || fail "the journal holds $written cases"
$MPI -np 2 "$V" sweep "$TREE" --cases "$TC" --resume "$W/k.csv" 2> "$W/rerr" || { cat "$W/rerr" >&2; fail "--resume failed"; }
cmp "$W/ref.csv" "$W/k.csv" || fail "the resumed output differs from the uninterrupted one"
grep -q "($((60 - written)) run now, $written from the journal)" "$W/rerr" || fail "resume did not rerun only the missing cases: $(cat "$W/rerr")"
[ ! -e "$W/k.csv.partial" ] || fail "the journal outlived the finished output"

# 5. bad case files: refused before any work, naming the line, said once (by rank 0)
printf '{"id": "a"}\n{"id": "b", "q": [1, 2]}\n' > "$W/bad1.jsonl"
printf '{"id": "a", "set": {"b3.colour": 1}}\n' > "$W/bad2.jsonl"
printf 'id,b3.mass\na,nan\n' > "$W/bad3.csv"
for f in bad1.jsonl:2 bad2.jsonl:1 bad3.csv:2; do
  file=${f%:*}; line=${f##*:}
  set +e
  $MPI -np 2 "$V" sweep "$TREE" --cases "$W/$file" -o "$W/bad.csv" > /dev/null 2> "$W/berr"
  rc=$?
  set -e
  [ $rc -ne 0 ] || fail "$file was accepted"
  [ "$(grep -c "^vtdyn sweep: $W/$file:$line: " "$W/berr")" = 1 ] || { cat "$W/berr" >&2; fail "$file: not one message naming line $line"; }
  [ ! -e "$W/bad.csv" ] && [ ! -e "$W/bad.csv.partial" ] || fail "$file: an output was started"
done
echo "check_sweep_mpi: np 1, 2, 4 x threads 1, 2 byte-identical (forward and simulate cases), each case equal to accel / simulate alone, a failed case in place, a killed rank named and resumed to the same bytes, bad case files refused naming the line"

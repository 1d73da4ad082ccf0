#!/usr/bin/env bash
# Sweep throughput (docs/sweep.md, docs/performance.md): cases per second of `vtdyn sweep` at
# np = 1, 2 (mpirun) and threads 1, 2, against the single-process batch API on the same cases
# (bench_sweep batch: vt_forward_batch, or an OpenMP loop of simulations) with as many threads as the
# sweep has cores; forward-dynamics cases and short rk4 simulations, on the seven robots and a
# 1024-body random tree. Rounds alternate the configurations; each keeps its fastest. CSV on stdout:
#   scene,kind,ms_per_case,config,cases_per_s,efficiency,bytes_per_case
#   bench/bench_sweep.sh [BUILD_DIR] [ROUNDS]     (KINDS="forward simulate", SCENES="... tree1024", SIM_N, SIM_N_BIG, SIM_T_BIG)
set -euo pipefail
B=${1:-build}
R=${2:-3}
V=$B/vtdyn
S=$B/bench/bench_sweep
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
export OMP_WAIT_POLICY=passive OPENBLAS_NUM_THREADS=1
MPI=(mpirun --oversubscribe --allow-run-as-root --bind-to none)
cd "$(dirname "$0")/.."
echo "# $(lscpu | sed -n 's/^Model name: *//p' | head -1), $(nproc) cores; $(date -u +%F)"
echo "scene,kind,ms_per_case,config,cases_per_s,efficiency,bytes_per_case"
"$V" generate random --n 1024 --seed 1 > "$W/tree1024.json"
scenes=${SCENES:-"data/urdf/double_pendulum.urdf data/urdf/ur5_robot.urdf data/urdf/panda.urdf data/urdf/rbd-iiwa.urdf
        data/urdf/solo12.urdf data/urdf/rbd-hyq.urdf data/urdf/rbd-atlas.urdf $W/tree1024.json"}
for scene in $scenes; do
  [ "$scene" = tree1024 ] && scene=$W/tree1024.json   # SCENES may name the generated tree
  name=$(basename "$scene"); name=${name%.*}
  big=0; [ "$name" = tree1024 ] && big=1
  for kind in ${KINDS:-forward simulate}; do
    if [ $kind = forward ]; then
      n=$([ $big = 1 ] && echo 2000 || echo 20000); sim=""; base_sim="0 0"
    else
      n=$([ $big = 1 ] && echo ${SIM_N_BIG:-200} || echo ${SIM_N:-400})
      tend=$([ $big = 1 ] && echo ${SIM_T_BIG:-0.01} || echo 0.25)
      sim="--simulate --integrator rk4 --dt 1e-3 --t-end $tend"; base_sim="$tend 1e-3"
    fi
    "$S" cases "$scene" $n 7 > "$W/cases.jsonl"
    declare -A best=()
    for r in $(seq "$R"); do
      for t in 1 2; do
        x=$("$S" batch "$scene" "$W/cases.jsonl" $t $base_sim 1 | awk '{print $2}')   # one round: each side the fastest of R
        k="batch_t$t"; [ -z "${best[$k]:-}" ] || awk "BEGIN{exit !($x > ${best[$k]})}" && best[$k]=$x
      done
      for np in 1 2; do
        for t in 1 2; do
          "${MPI[@]}" -np $np "$V" sweep "$scene" --cases "$W/cases.jsonl" $sim --threads $t -o "$W/out.csv" 2> "$W/err" \
            || { cat "$W/err" >&2; exit 1; }
          x=$(sed -n 's/.* s wall, \([0-9.e+]*\) cases\/s.*/\1/p' "$W/err")
          k="sweep_np${np}_t$t"; [ -z "${best[$k]:-}" ] || awk "BEGIN{exit !($x > ${best[$k]})}" && best[$k]=$x
        done
      done
    done
    bytes=$(( $(wc -c < "$W/out.csv") / n ))
    ms=$(awk "BEGIN{printf \"%.4g\", 1000 / ${best[batch_t1]}}")
    for k in batch_t1 batch_t2 sweep_np1_t1 sweep_np1_t2 sweep_np2_t1 sweep_np2_t2; do
      cores=1; case $k in *t2|*np2_t1) cores=2 ;; esac; [ $k = sweep_np2_t2 ] && cores=4
      ref=${best[batch_t$(( cores > 2 ? 2 : cores ))]}
      eff=$(awk "BEGIN{printf \"%.3f\", ${best[$k]} / $ref}")
      echo "$name,$kind,$ms,$k,${best[$k]},$eff,$bytes"
    done
    unset best
  done
done

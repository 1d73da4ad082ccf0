#!/usr/bin/env bash
# The cost of a simulation step against n (bench_sim's CSV) as a PNG: ns per body per step, one line
# per method (forward dynamics alone for scale), one panel per case (chain and modal chain with 1 loop; random trees
# with 1 and 10 loops), the CPU named in the title.
#   bench/plot_sim.sh [CSV] [PNG]   (default: bench/results-sim.csv -> docs/img/sim-scaling.png)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
csv=${1:-$root/bench/results-sim.csv}
png=${2:-$root/docs/img/sim-scaling.png}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cpu=$(sed -n 's/^# bench_sim on \(.*\), one thread.*/\1/p' "$csv")
methods="forward euler rk4 rk4+baumgarte rk4+projection euler+projection dopri5+baumgarte bdf+baumgarte"
for c in "chain 1" "modal 1" "random 1" "random 10"; do
  set -- $c
  for m in $methods; do
    awk -F, -v k="$1" -v l="$2" -v m="$m" '$1 == k && $3 == l && $4 == m && $5 != "failed" {print $2, $5}' "$csv" > "$tmp/$1-$2-$m.dat"
  done
done
{
  echo "set terminal pngcairo size 2000,480 font ',10' noenhanced"
  echo "set output '$png'"
  echo "set multiplot layout 1,4 title 'ns per body per step against n, one thread, dt 1e-4 ($cpu; build/bench/bench_sim)'"
  echo "set logscale xy; set grid; set xlabel 'bodies n'; set ylabel 'ns per body per step'; set key top left"
  for c in "chain 1" "modal 1" "random 1" "random 10"; do
    set -- $c
    printf "set title '%s, %s loop(s)'\nplot " "$1" "$2"
    sep=""
    for m in $methods; do
      printf "%s'%s' using 1:2 with linespoints title '%s'" "$sep" "$tmp/$1-$2-$m.dat" "$m"
      sep=", "
    done
    printf "\n"
  done
  echo "unset multiplot"
} > "$tmp/plot.gp"
gnuplot "$tmp/plot.gp"
echo "$png"

#!/usr/bin/env bash
# Plots of the work-precision study: bench_accuracy's CSV -> PNGs (gnuplot), and the table of the
# cheapest run reaching 1e-6 and 1e-9 (markdown, on standard output) that docs/accuracy.md shows.
#   docs/img/accuracy-PROBLEM.png   error at t_end against wall time and against right-hand sides,
#                                   one line per integrator (the classic work-precision diagram)
#   docs/img/accuracy-dynamics.png  the dynamics itself: error against the long-double dense method
#                                   and time per call, O(n) passes vs the dense method, chains of 10..10^4
# Every plot names its scene, its time span, what a point's parameter is, and the CPU (the CSV's
# meta rows, written by bench_accuracy).
# Usage: bench/plot_accuracy.sh [CSV] [OUTDIR]
#   (default: run build/bench/bench_accuracy into bench/results-accuracy.csv, write docs/img)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
csv=${1:-}
out=${2:-$root/docs/img}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
if [ -z "$csv" ]; then
  csv="$root/bench/results-accuracy.csv"
  OPENBLAS_NUM_THREADS=1 "$root/build/bench/bench_accuracy" > "$csv"
fi
mkdir -p "$out"
# meta rows: meta,KEY,T_END,VALUE (the value may hold commas)
meta() { awk -F, -v k="$1" -v f="$2" '$1 == "meta" && $2 == k { if (f == "t") print $3; else { sub(/^[^,]*,[^,]*,[^,]*,/, ""); print } }' "$csv"; }
cpu=$(meta cpu v)
[ -n "$cpu" ] || { echo "plot_accuracy: $csv has no meta,cpu row (made by an older bench_accuracy)" >&2; exit 1; }
methods="euler symplectic-euler rk4 dopri5 bdf"
# colours readable on white (no yellow), one point type each
style() {
  case $1 in
    euler) echo 'lc rgb "#1f77b4" pt 5' ;;
    symplectic-euler) echo 'lc rgb "#9467bd" pt 9' ;;
    rk4) echo 'lc rgb "#2ca02c" pt 7' ;;
    dopri5) echo 'lc rgb "#d62728" pt 13' ;;
    bdf) echo 'lc rgb "#e6550d" pt 11' ;;
  esac
}
preamble='set terminal pngcairo size 1200,500 font "DejaVu Sans,10"
set logscale xy
set format x "10^{%L}"
set format y "10^{%L}"
set grid'
for p in pendulum10 fourbar stiffarm spinner tree1000; do
  what=$(meta "$p" v)
  tend=$(meta "$p" t)
  plots_t=""
  plots_e=""
  missing=""
  for m in $methods; do
    # columns: param error evaluations wall (failed runs left out)
    awk -F, -v p="$p" -v m="$m" '$1 == "run" && $2 == p && $3 == m && $5 != "failed" && $5 > 0 {print $4, $5, $8, $9}' "$csv" > "$tmp/$p-$m.dat"
    if [ -s "$tmp/$p-$m.dat" ]; then
      plots_t="$plots_t${plots_t:+, }\"$tmp/$p-$m.dat\" using 4:2 with linespoints $(style $m) lw 1.5 title \"$m\""
      plots_e="$plots_e${plots_e:+, }\"$tmp/$p-$m.dat\" using 3:2 with linespoints $(style $m) lw 1.5 title \"$m\""
    else
      missing="$missing${missing:+, }$m"
    fi
  done
  note="points: the step halved from run to run (euler, symplectic-euler, rk4), rtol 1e-3, 1e-4, ... (dopri5, bdf; atol = rtol/1000)"
  [ -z "$missing" ] || note="$note; not run: $missing (docs/accuracy.md says why)"
  gnuplot <<GP
$preamble
set output "$out/accuracy-$p.png"
set multiplot layout 1,2 title "$p: $what, t = 0 .. $tend s\n{/*0.9 error at t = $tend s against a converged run; $cpu, 1 thread}\n{/*0.85 $note}"
set key bottom left
set ylabel "max |error| over q and v at the end time"
set xlabel "wall time (s)"
plot $plots_t
set xlabel "right-hand-side evaluations"
plot $plots_e
unset multiplot
GP
done
k=0
for m in "O(n) passes (double)" "dense (double)" "dense (long double)"; do
  awk -F, -v m="$m" '$1 == "dyn" && $3 == m {print $2, ($4 == "" ? "NaN" : $4), $5}' "$csv" > "$tmp/dyn-$k.dat"
  k=$((k + 1))
done
gnuplot <<GP
$preamble
set output "$out/accuracy-dynamics.png"
set multiplot layout 1,2 title "forward dynamics of a revolute chain (generate chain --n N) at its generated state\n{/*0.9 O(n) passes against the dense O(n^3) method; $cpu, 1 thread; a point per chain length N}"
set key top left
set xlabel "bodies N"
set ylabel "relative error against the long-double dense method"
plot "$tmp/dyn-0.dat" using 1:2 with linespoints lc rgb "#d62728" pt 7 lw 1.5 title "O(n) passes, double", \
     "$tmp/dyn-1.dat" using 1:2 with linespoints lc rgb "#1f77b4" pt 5 lw 1.5 title "dense, double"
set ylabel "ns per call"
plot "$tmp/dyn-0.dat" using 1:3 with linespoints lc rgb "#d62728" pt 7 lw 1.5 title "O(n) passes, double", \
     "$tmp/dyn-1.dat" using 1:3 with linespoints lc rgb "#1f77b4" pt 5 lw 1.5 title "dense, double", \
     "$tmp/dyn-2.dat" using 1:3 with linespoints lc rgb "#2ca02c" pt 9 lw 1.5 title "dense, long double"
unset multiplot
GP
ls "$out"/accuracy-*.png >&2
# the cheapest run (by wall time) of each method reaching each error level
echo "| problem | error | $(echo $methods | sed 's/ / | /g') |"
echo "|---|---|---|---|---|---|---|"
for p in pendulum10 fourbar stiffarm spinner tree1000; do
  for lvl in 1e-6 1e-9; do
    row="| $p | $lvl |"
    for m in $methods; do
      cell=$(awk -F, -v p="$p" -v m="$m" -v l="$lvl" '$1 == "run" && $2 == p && $3 == m && $5 != "failed" && $5 + 0 > 0 && $5 + 0 <= l + 0 {
               if (best == "" || $9 + 0 < best + 0) { best = $9; ev = $8 } }
             END { if (best == "") print "-"; else if (best < 1) printf "%.3g ms / %d\n", best * 1e3, ev; else printf "%.3g s / %d\n", best, ev }' "$csv")
      row="$row $cell |"
    done
    echo "$row"
  done
done

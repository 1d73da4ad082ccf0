#!/usr/bin/env bash
# Counted, not timed: floating-point operations, instructions, data references and memory traffic per
# body per forward-dynamics call, for each kernel the passes specialise. Each scene runs under
# valgrind twice (CALLS1 and CALLS2 calls, bench_count) and the difference is divided by the extra
# calls and the bodies, so that generation, compilation and start-up cancel.
#   flops     callgrind's per-instruction execution counts (--dump-instr=yes) weighted by what each
#             instruction of the binary and libm computes (objdump): a scalar add, subtract, multiply,
#             divide or square root 1, a packed one 2 (xmm) or 4 (ymm), a fused multiply-add twice
#             that; moves, negations (xor), comparisons, min/max and conversions 0
#   instr     instructions executed (callgrind's Ir)
#   refs_B    bytes the kernels read and write: cachegrind's data references times 8
#   traffic_B the lines that miss a simulated 256 KiB last-level cache (cachegrind --LL=262144,16,64,
#             read and write misses times 64 bytes; write-backs are not simulated): on a tree much
#             larger than that cache this is the unique memory a body touches per call, what a
#             host's DRAM has to move per body
# CSV on stdout. Usage: bench/count.sh [n] [build dir]  (from the repository root; valgrind needed)
set -euo pipefail
n=${1:-1024}
root=$(cd "$(dirname "$0")/.." && pwd)
build=${2:-$root/build}
bin=$build/bench/bench_count
[ -x "$bin" ] || cmake --build "$build" -j2 --target bench_count >/dev/null
command -v valgrind >/dev/null || { echo "count.sh: valgrind is not installed" >&2; exit 1; }
CALLS1=${CALLS1:-2}
CALLS2=${CALLS2:-6}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
libm=$(ldd "$bin" | awk '/libm\.so/ {print $3}')

# address -> flops of one instruction, for the binary and libm (addresses as hex without leading zeros:
# objdump's and callgrind's spellings meet there, in any awk)
weights() { # object file, prefix
  objdump -d --no-show-raw-insn "$1" | awk -v pre="$2" '
    /^ *[0-9a-f]+:\t/ {
      addr = $1; sub(":", "", addr); sub(/^0+/, "", addr); op = $2; w = 0
      if (op ~ /^v?(add|sub|mul|div|sqrt)s[sd]$/) w = 1
      else if (op ~ /^v?(add|sub|mul|div|sqrt)p[sd]$/) w = ($0 ~ /%ymm/) ? 4 : 2
      else if (op ~ /^vf(n)?m(add|sub)[0-9]+s[sd]$/) w = 2
      else if (op ~ /^vf(n)?m(add|sub)[0-9]+p[sd]$/) w = ($0 ~ /%ymm/) ? 8 : 4
      else if (op ~ /^f(add|sub|subr|mul|div|divr|sqrt)p?$/) w = 1
      if (w) printf "%s:%s %d\n", pre, addr, w
    }'
}
weights "$bin" main > "$tmp/w"
[ -n "$libm" ] && weights "$libm" libm >> "$tmp/w"

# callgrind output -> "flops instr"
flops_of() {
  awk -v wfile="$tmp/w" -v bin="$bin" -v libm="$libm" '
    BEGIN { while ((getline l < wfile) > 0) { split(l, f, " "); W[f[1]] = f[2] } }
    /^ob=/ { o = substr($0, 4); pre = (o == bin) ? "main" : (o == libm) ? "libm" : ""; next }
    /^calls=/ { skip = 1; next }
    /^0x/ {
      if (skip) { skip = 0; next }
      c = $3; ir += c
      if (pre != "") { a = $1; sub(/^0x0*/, "", a); k = pre ":" a; if (k in W) fl += c * W[k] }
      next
    }
    END { printf "%.0f %.0f\n", fl, ir }' "$1"
}

# cachegrind summary -> "refs lines_missed"
traffic_of() {
  awk '/^events:/ { for (i = 2; i <= NF; i++) col[$i] = i - 1 }
       /^summary:/ { printf "%.0f %.0f\n", $(1 + col["Dr"]) + $(1 + col["Dw"]), $(1 + col["DLmr"]) + $(1 + col["DLmw"]) }' "$1"
}

measure() { # label, then bench_count's arguments without the call count
  local label=$1; shift
  local kind=$1 nn=$2 joint=$3 modes=$4 rot=${5:-0}
  for c in $CALLS1 $CALLS2; do
    valgrind --tool=callgrind --dump-instr=yes --compress-strings=no --compress-pos=no \
      --callgrind-out-file="$tmp/cg.$c" "$bin" "$kind" "$nn" "$joint" "$modes" "$c" "$rot" >/dev/null 2>&1
    valgrind --tool=cachegrind --cache-sim=yes --I1=32768,8,64 --D1=32768,8,64 --LL=262144,16,64 \
      --cachegrind-out-file="$tmp/cc.$c" "$bin" "$kind" "$nn" "$joint" "$modes" "$c" "$rot" >/dev/null 2>&1
  done
  read -r f1 i1 < <(flops_of "$tmp/cg.$CALLS1")
  read -r f2 i2 < <(flops_of "$tmp/cg.$CALLS2")
  read -r r1 l1 < <(traffic_of "$tmp/cc.$CALLS1")
  read -r r2 l2 < <(traffic_of "$tmp/cc.$CALLS2")
  awk -v L="$label" -v n="$nn" -v k=$((CALLS2 - CALLS1)) -v f="$((f2 - f1))" -v i="$((i2 - i1))" \
      -v r="$((r2 - r1))" -v l="$((l2 - l1))" \
      'BEGIN { d = k * n; printf "%s,%d,%.0f,%.0f,%.0f,%.0f\n", L, n, f / d, i / d, 8 * r / d, 64 * l / d }'
}

echo "kernel,n,flops,instr,refs_B,traffic_B"
measure "revolute sparse (chain)" chain "$n" revolute 0
measure "revolute sparse (binary)" binary "$n" revolute 0
measure "revolute sparse (random)" random "$n" revolute 0
measure "revolute general (chain; rotated origins)" chain "$n" revolute 0 1
measure "prismatic (chain)" chain "$n" prismatic 0
measure "spherical (chain)" chain "$n" spherical 0
measure "mixed (random)" random "$n" mixed 0
for m in 1 2 4 8; do measure "modal $m (chain; revolute; nodes)" chain "$n" revolute "$m"; done

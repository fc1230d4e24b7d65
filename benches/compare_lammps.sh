#!/usr/bin/env bash
# granrheo against LAMMPS on the same packing, one core, interleaved round
# by round so that the host's drift falls on all three alike:
# `granrheo bench throughput` (oscillatory shear between the walls), LAMMPS
# `pair_style granular` with granrheo's contact law and LAMMPS
# `gran/hooke/history` (benches/lammps_in.lmp; walls held still). Prints
# ns per grain-step, per run and the median per code, and the ratios.
#
#   benches/compare_lammps.sh [--grains N] [--rounds R] [--steps S] [GRANRHEO]
#
# Needs `lmp` (Debian's lammps package) and python3. The packing (P̂ = 1e-3,
# seed 1) is prepared once into $GRANRHEO_BENCH_DIR (default
# /tmp/granrheo-bench), sheared one cycle, and its last frame converted by
# benches/lammps_data.py.
set -euo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
grains=4000
rounds=3
steps=20000
bin=""
while (($#)); do
    case "$1" in
        --grains) grains="$2"; shift 2 ;;
        --rounds) rounds="$2"; shift 2 ;;
        --steps) steps="$2"; shift 2 ;;
        -*) echo "compare_lammps.sh: unexpected argument $1" >&2; exit 2 ;;
        *) bin="$1"; shift ;;
    esac
done
bin="${bin:-${CARGO_TARGET_DIR:-$here/../target}/release/granrheo}"
command -v lmp > /dev/null || { echo "compare_lammps.sh: lmp not found (apt install lammps)" >&2; exit 2; }
[ -x "$bin" ] || { echo "compare_lammps.sh: no granrheo binary at $bin" >&2; exit 2; }

dir="${GRANRHEO_BENCH_DIR:-/tmp/granrheo-bench}"
mkdir -p "$dir"
ckpt="$dir/p$grains.ckpt"
data="$dir/p$grains.data"
[ -f "$ckpt" ] || "$bin" prepare --grains "$grains" --pressure 1e-3 --seed 1 --threads 1 \
    --quiet --packing "$ckpt" > /dev/null
if [ ! -f "$data" ]; then
    "$bin" run --packing "$ckpt" --amplitude 1e-2 --frequency 1e-2 --warmup-cycles 0 \
        --cycles 1 --samples-per-cycle 40 --threads 1 --quiet --out "$dir/lammps-source" \
        --trajectory "$dir/lammps-source.dump" --trajectory-frames 1
    python3 "$here/lammps_data.py" "$dir/lammps-source.dump" "$data"
fi

results="$dir/lammps.tsv"
: > "$results"
lammps_ns() { # style -> ns per grain-step
    local log="$dir/lmp-$1.log"
    lmp -in "$here/lammps_in.lmp" -var data "$data" -var style "$1" -var steps "$steps" \
        -log none -screen "$log"
    awk -v n="$grains" '/^Loop time of/ { printf "%.2f\n", $4 / ($9 * n) * 1e9 }' "$log"
}
for r in $(seq 1 "$rounds"); do
    g=$("$bin" bench throughput --grains "$grains" --packing "$ckpt" --threads 1 \
        --steps "$steps" --blocks 3 | python3 -c 'import json,sys; print("%.2f" % json.load(sys.stdin)["ns_per_grain_step"])')
    a=$(lammps_ns granular)
    b=$(lammps_ns hooke)
    printf 'round %d: granrheo %s, LAMMPS granular %s, LAMMPS gran/hooke/history %s ns per grain-step\n' "$r" "$g" "$a" "$b"
    printf '%s\t%s\t%s\n' "$g" "$a" "$b" >> "$results"
done
python3 - "$results" <<'PY'
import statistics, sys
rows = [list(map(float, l.split())) for l in open(sys.argv[1]) if l.strip()]
g, a, b = (statistics.median(c) for c in zip(*rows))
print(f"median: granrheo {g:.1f}, granular {a:.1f} ({a / g:.2f}x), gran/hooke/history {b:.1f} ({b / g:.2f}x) ns per grain-step")
PY

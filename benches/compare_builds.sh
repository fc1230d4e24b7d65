#!/usr/bin/env bash
# Side-by-side speed of granrheo builds: `bench throughput` of each binary on
# the same packings, interleaved round by round so that the host's drift
# (±30 % here) falls on all of them alike, for N = 1000 and 4000 on one and
# two threads. Prints one line per run and, per case, each build's median
# ns per grain-step and its ratio to the first build's.
#
#   benches/compare_builds.sh [--rounds R] [--steps S] NAME=BINARY [NAME=BINARY ...]
#   e.g. benches/compare_builds.sh old=/tmp/granrheo-old new=target/release/granrheo
#
# An entry NAME=BINARY:ENV=VALUE runs that binary with ENV=VALUE set. The
# packings (P̂ = 1e-3, seed 1, frictionless) are prepared once by the first
# binary into $GRANRHEO_BENCH_DIR (default /tmp/granrheo-bench).
set -euo pipefail

rounds=5
steps=20000
builds=()
while (($#)); do
    case "$1" in
        --rounds) rounds="$2"; shift 2 ;;
        --steps) steps="$2"; shift 2 ;;
        *=*) builds+=("$1"); shift ;;
        *) echo "compare_builds.sh: unexpected argument $1" >&2; exit 2 ;;
    esac
done
((${#builds[@]})) || { echo "compare_builds.sh: give at least one NAME=BINARY" >&2; exit 2; }

dir="${GRANRHEO_BENCH_DIR:-/tmp/granrheo-bench}"
mkdir -p "$dir"
first="${builds[0]#*=}"
first="${first%%:*}"
for n in 1000 4000; do
    [ -f "$dir/p$n.ckpt" ] || "$first" prepare --grains "$n" --pressure 1e-3 --seed 1 \
        --threads 1 --quiet --packing "$dir/p$n.ckpt" > /dev/null
done

results="$dir/results.tsv"
: > "$results"
for r in $(seq 1 "$rounds"); do
    for n in 1000 4000; do
        for t in 1 2; do
            for b in "${builds[@]}"; do
                name="${b%%=*}"
                spec="${b#*=}"
                bin="${spec%%:*}"
                env=()
                [[ "$spec" == *:* ]] && env=("${spec#*:}")
                ns=$(env "${env[@]}" "$bin" bench throughput --grains "$n" --threads "$t" \
                    --packing "$dir/p$n.ckpt" --steps "$steps" --blocks 5 |
                    python3 -c 'import json,sys; print(json.load(sys.stdin)["ns_per_grain_step"])')
                printf '%s\t%s\t%s\t%s\t%s\n' "$r" "$n" "$t" "$name" "$ns" | tee -a "$results"
            done
        done
    done
done

python3 - "$results" "${builds[@]%%=*}" <<'PY'
import statistics, sys
path, names = sys.argv[1], sys.argv[2:]
rows = [line.split("\t") for line in open(path).read().splitlines()]
print(f"\n{'N':>5} {'threads':>7}  " + "  ".join(f"{n:>18}" for n in names))
for n in ("1000", "4000"):
    for t in ("1", "2"):
        med = {b: statistics.median(float(r[4]) for r in rows if r[1:4] == [n, t, b]) for b in names}
        base = med[names[0]]
        cells = [f"{med[b]:7.2f} ns ({base / med[b]:.3f})" for b in names]
        print(f"{n:>5} {t:>7}  " + "  ".join(f"{c:>18}" for c in cells))
print("\nns per grain-step, median over the rounds of each run's median block;"
      " in brackets the first build's time over this build's (above 1: faster).")
PY

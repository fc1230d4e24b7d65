#!/usr/bin/env bash
# An amplitude sweep against fresh packings at the paper's settings: on each
# packing of a `bench accuracy` campaign (P̂ = 1e-3, N = 4000, seeds 1-3),
# `run --amplitudes` through γ0/P̂ = 0.1, 1, 10 at f = 1e-4 with W + C cycles
# per step, then each step's G′ and G″ against the campaign's fresh 10 + 10
# reference on the same packing, with the reference's spread between
# packings. Runs the sweeps not yet in DIR/stepsweep/ (two at a time).
#
#   benches/step_sweep_accuracy.sh [--warmup W] [--cycles C] [--bin GRANRHEO] DIR
#   e.g. granrheo bench accuracy --out bench-accuracy && benches/step_sweep_accuracy.sh bench-accuracy
set -euo pipefail

warmup=2
cycles=5
bin=granrheo
dir=""
while (($#)); do
    case "$1" in
        --warmup) warmup="$2"; shift 2 ;;
        --cycles) cycles="$2"; shift 2 ;;
        --bin) bin="$2"; shift 2 ;;
        *) dir="$1"; shift ;;
    esac
done
[ -n "$dir" ] || { echo "step_sweep_accuracy.sh: give the bench accuracy folder" >&2; exit 2; }

pids=()
for s in 1 2 3; do
    out="$dir/stepsweep/s${s}_w${warmup}c${cycles}"
    [ -f "$out/steps.csv" ] && [ "$(wc -l < "$out/steps.csv")" -eq 4 ] && continue
    "$bin" run --packing "$dir/packings/P0.001_frictionless_N4000_s$s.ckpt" --friction 1 \
        --frequency 1e-4 --amplitudes 1e-4,1e-3,1e-2 --warmup-cycles "$warmup" \
        --cycles "$cycles" --threads 1 --quiet --out "$out" &
    pids+=($!)
    if ((${#pids[@]} == 2)); then wait "${pids[0]}"; pids=("${pids[@]:1}"); fi
done
for p in "${pids[@]}"; do wait "$p"; done

python3 - "$dir" "$warmup" "$cycles" <<'PY'
import csv, json, statistics as st, sys
d, w, c = sys.argv[1], sys.argv[2], sys.argv[3]
ref = d + "/runs/P0.001_mu1_frictionless_g{g}_N4000_f0.0001_dt0.05_skin0.3_c20_M200_s{s}.json"
def fresh(g, s):
    m = json.load(open(ref.format(g=g, s=s)))["moduli"][10:20]
    return st.mean(x["storage"] for x in m), st.mean(x["loss"] for x in m)
def swept(s):
    rows = csv.DictReader(open(f"{d}/stepsweep/s{s}_w{w}c{c}/steps.csv"))
    return {float(r["strain_amplitude"]): (float(r["storage_modulus"]), float(r["loss_modulus"])) for r in rows}
seeds = [1, 2, 3]
print(f"amplitude sweep ({w} + {c} cycles per step) against fresh packings (10 + 10), P = 1e-3, seeds 1-3")
print("| γ0/P̂ | modulus | fresh (mean ± sd) | sweep | difference | per packing | spread between packings |")
print("| --- | --- | --- | --- | --- | --- | --- |")
for g, name in [(1e-4, "0.0001"), (1e-3, "0.001"), (1e-2, "0.01")]:
    for k, mod in [(0, "G′"), (1, "G″")]:
        f = [fresh(name, s)[k] for s in seeds]
        v = [swept(s)[g][k] for s in seeds]
        mf, sf, mv = st.mean(f), st.stdev(f), st.mean(v)
        per = ", ".join(f"{b / a - 1:+.1%}" for a, b in zip(f, v))
        print(f"| {g / 1e-3:g} | {mod} | {mf:.4e} ± {sf:.1e} | {mv:.4e} | {mv / mf - 1:+.1%} | {per} | {sf / mf:.1%} |")
PY

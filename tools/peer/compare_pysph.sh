#!/usr/bin/env bash
# Peer comparison: scour's dam break against PySPH 1.0b2's (WCSPH, OpenMP), at matched
# fluid particle counts, on the same machine in the same run.
#
#   tools/peer/compare_pysph.sh [FLUID_PARTICLES] [STEPS] [THREADS] [T_STAR] [PAIRS]
#                                                            (25000 200 2 0 3)
#
# PAIRS runs of both codes, one after the other, each pair giving a ratio; the
# median ratio is the result. A shared VM's speed drifts by tens of per cent within
# minutes, and a single pair's ratio with it: the pairs show the spread.
#
# T_STAR > 0 times the steps after both columns have collapsed for the same
# dimensionless time t sqrt(g/H) (H: the column's height, 2 m in PySPH's example,
# 0.292 m in scour's bench): from the initial lattice, which neighbours lie within a
# radius repeats from particle to particle and the pair loops' branches are
# predicted, which no real run sees. PySPH runs twice (the warm-up alone, then with
# the timed steps) and the difference of its loop times is the timed steps'.
#
# The first call installs PySPH 1.0b2 from PyPI into target/peer/pysph-venv (a few
# minutes: it compiles its Cython extensions) and PySPH compiles the dam break's
# kernels on its first run; neither is timed. Rates count fluid particle-steps per
# second of the time-stepping loop alone (PySPH's "Run took", scour's bench loop).
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
fluid=${1:-25000}
steps=${2:-200}
threads=${3:-2}
tstar=${4:-0}
pairs=${5:-3}
venv="$root/target/peer/pysph-venv"
work="$root/target/peer/pysph-run"

if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import pysph" 2>/dev/null; then
    echo "installing PySPH 1.0b2 into $venv ..."
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --upgrade pip setuptools wheel
    "$venv/bin/pip" install --quiet "pysph==1.0b2"
fi

# PySPH's column is 1 m x 2 m: dx = sqrt(2 / N) gives N fluid particles.
dx=$(python3 -c "print(f'{(2.0 / $fluid) ** 0.5:.6g}')")
pysph() {
    rm -rf "$work"
    OMP_NUM_THREADS=$threads "$venv/bin/python" "$root/tools/peer/pysph_dam_break.py" \
        --dx "$dx" --openmp --max-steps "$1" --disable-output -d "$work" 2>&1
}
echo "PySPH: compiling the dam break at dx = $dx ..."
pysph 1 >/dev/null
# PySPH's first step: dt = 0.125 h / c0, h = 1.3 dx, c0 = 10 sqrt(2 g H), H = 2 m.
warm_up=$(python3 -c "
import math
dt = 0.125 * 1.3 * $dx / (10 * math.sqrt(2 * 9.81 * 2.0))
print(math.ceil($tstar * math.sqrt(2.0 / 9.81) / dt))")
loop_seconds() { echo "$1" | sed -n 's/^Run took: \([0-9.e+-]*\) secs.*/\1/p'; }
echo "scour: building the bench ..."
cargo build --quiet --release -p scour-tools --bin bench --manifest-path "$root/Cargo.toml"
scour_warm_up_s=$(python3 -c "import math; print($tstar * math.sqrt(2 * 0.146 / 9.81))")

results=()
for pair in $(seq "$pairs"); do
    echo "pair $pair of $pairs: PySPH, then scour ..."
    log=$(pysph $((warm_up + steps)))
    pysph_fluid=$(echo "$log" | sed -n 's/.*fluid = \([0-9]*\),.*/\1/p')
    pysph_seconds=$(loop_seconds "$log")
    if [ "$warm_up" -gt 0 ]; then
        warm_seconds=$(loop_seconds "$(pysph "$warm_up")")
        pysph_seconds=$(python3 -c "print($pysph_seconds - $warm_seconds)")
    fi
    row=$("$root/target/release/bench" --case dam_break --sizes "$fluid" --threads "$threads" \
        --steps "$steps" --warm-up-s "$scour_warm_up_s" | tail -n 1)
    scour_fluid=$(echo "$row" | awk -F'|' '{gsub(/ /, "", $2); print $2}')
    scour_rate=$(echo "$row" | awk -F'|' '{gsub(/ /, "", $8); print $8}')
    results+=("$pysph_fluid $pysph_seconds $scour_fluid $scour_rate")
done

python3 - "$steps" "$threads" "$tstar" "${results[@]}" <<'PY'
import statistics, sys
steps, threads, tstar = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
print("\n| pair | code | fluid particles | threads | steps | fluid particle-steps/s | ratio |")
print("|---:|---|---:|---:|---:|---:|---:|")
ratios = []
for k, result in enumerate(sys.argv[4:], start=1):
    pysph_fluid, pysph_seconds, scour_fluid, scour_rate = result.split()
    pysph_rate = int(pysph_fluid) * steps / float(pysph_seconds)
    ratio = float(scour_rate) / pysph_rate
    ratios.append(ratio)
    print(f"| {k} | PySPH 1.0b2 (WCSPH, OpenMP) | {pysph_fluid} | {threads} | {steps} | {pysph_rate:.3e} | |")
    print(f"| {k} | scour (E-MPS) | {scour_fluid} | {threads} | {steps} | {float(scour_rate):.3e} | {ratio:.2f}x |")
spread = f"{min(ratios):.2f}-{max(ratios):.2f}x over {len(ratios)} pairs"
print(f"\nscour / PySPH: {statistics.median(ratios):.2f}x, the median ({spread}; "
      f"timed from t sqrt(g/H) = {tstar})")
PY

#!/usr/bin/env bash
# Peer comparison: scour's dam break against PySPH 1.0b2's (WCSPH, OpenMP), at matched
# fluid particle counts, on the same machine in the same run.
#
#   tools/peer/compare_pysph.sh [FLUID_PARTICLES] [STEPS] [THREADS]    (25000 200 2)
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
log=$(pysph "$steps")
pysph_fluid=$(echo "$log" | sed -n 's/.*fluid = \([0-9]*\),.*/\1/p')
pysph_seconds=$(echo "$log" | sed -n 's/^Run took: \([0-9.e+-]*\) secs.*/\1/p')

echo "scour: building the bench ..."
cargo build --quiet --release -p scour-tools --bin bench --manifest-path "$root/Cargo.toml"
row=$("$root/target/release/bench" --case dam_break --sizes "$fluid" --threads "$threads" \
    --steps "$steps" | tail -n 1)
scour_fluid=$(echo "$row" | awk -F'|' '{gsub(/ /, "", $2); print $2}')
scour_rate=$(echo "$row" | awk -F'|' '{gsub(/ /, "", $8); print $8}')

python3 - "$pysph_fluid" "$pysph_seconds" "$steps" "$scour_fluid" "$scour_rate" "$threads" <<'PY'
import sys
pysph_fluid, pysph_seconds, steps = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
scour_fluid, scour_rate, threads = int(sys.argv[4]), float(sys.argv[5]), int(sys.argv[6])
pysph_rate = pysph_fluid * steps / pysph_seconds
print(f"\n| code | fluid particles | threads | steps | fluid particle-steps/s |")
print("|---|---:|---:|---:|---:|")
print(f"| PySPH 1.0b2 (WCSPH, OpenMP) | {pysph_fluid} | {threads} | {steps} | {pysph_rate:.3e} |")
print(f"| scour (E-MPS) | {scour_fluid} | {threads} | {steps} | {scour_rate:.3e} |")
print(f"\nscour / PySPH: {scour_rate / pysph_rate:.2f}x")
PY

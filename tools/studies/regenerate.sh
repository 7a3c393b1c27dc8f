#!/usr/bin/env bash
# Runs every shipped study and writes docs/accuracy-cost.md (the tables that the
# README's "What accuracy costs" section shows), figures under docs/studies/.
#
#   tools/studies/regenerate.sh          # about 40 minutes on two cores
#   FULL=1 tools/studies/regenerate.sh   # also the dam break at L/160 (hours)
#   REPORT=1 tools/studies/regenerate.sh # only rewrite the reports from runs/studies
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --quiet
scour=target/release/scour
out=runs/studies
mkdir -p "$out" docs/studies
dam_points="0,1,2"
if [[ "${FULL:-0}" == 1 ]]; then dam_points="0,1,2,3"; fi
report=()
if [[ "${REPORT:-0}" == 1 ]]; then report=(--report-only); fi
run() { # study file, extra arguments
    local name; name=$(basename "$1" .ron)
    "$scour" study "$1" --out "$out/$name" "${report[@]}" "${@:2}"
    mkdir -p "docs/studies/$name"
    cp "$out/$name"/*.svg "docs/studies/$name/"
}
run tools/studies/still_tank.ron
run tools/studies/still_tank_corrected.ron
run tools/studies/still_tank_gradient.ron
run tools/studies/settling.ron
run tools/studies/dam_break_spacing.ron --points "$dam_points"
run tools/studies/dam_break_sound_speed.ron
run tools/studies/dam_break_time_step.ron
run tools/studies/weir_case1_spacing.ron
run tools/studies/dam_break_gradient.ron
run tools/studies/weir_case1_gradient.ron
{
    echo "<!-- Written by tools/studies/regenerate.sh on $(date -u +%Y-%m-%d), $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs). -->"
    for name in still_tank still_tank_corrected still_tank_gradient settling dam_break_spacing dam_break_sound_speed dam_break_time_step weir_case1_spacing dam_break_gradient weir_case1_gradient; do
        echo
        sed "s|^### |#### |" "$out/$name/study.md"
        echo
        echo "![error against wall time](studies/$name/error_vs_wall_time.svg) ![error against spacing](studies/$name/error_vs_spacing.svg)"
    done
} > docs/accuracy-cost.md
echo "wrote docs/accuracy-cost.md"

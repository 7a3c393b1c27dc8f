#!/usr/bin/env bash
# What `--live` costs the run: weir Case 1 with a particle frame at every output
# (every 0.005 s, for 1 s: about 1000 messages, 7 MB), interleaved rounds of
#   plain    no --live
#   idle     --live, no client
#   stalled  --live, a client that subscribes to everything and never reads
#            (tools/python/live_client.py stall)
# Prints each run's wall time, particle-steps/s and live_frames_dropped, then the
# minimum and median wall time of each variant.
#
#   tools/bench/live.sh [ROUNDS]      (default 3; needs a release build)
# PYTHON: a Python with tools/python/requirements.txt (default: the venv that
# `cargo test --release --test live` makes under target/tmp).
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=${1:-3}
scour=target/release/scour
python=${PYTHON:-target/tmp/foxglove-venv/bin/python}
[[ -x $scour ]] || { echo "build first: cargo build --release" >&2; exit 2; }
"$python" -c "import websockets, foxglove_schemas_protobuf" 2>/dev/null || {
  echo "no Python with tools/python/requirements.txt at $python: set PYTHON, or run cargo test --release --test live once" >&2
  exit 2
}
out=$(mktemp -d)
trap 'rm -rf "$out"; pkill -f "live_client.py stall" 2>/dev/null || true' EXIT
args=(scenes/weir_case1.ron --quiet --until 1.0 --threads 2
      --set output.interval_s=0.005 --set output.recording.particles_interval_s=0.005)
report() { # variant dir
  python3 - "$1" "$2/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[2]))
print(f"{sys.argv[1]:8} wall {s['wall_time_s']:7.2f} s  {s['particle_steps_per_s']:.3e} particle-steps/s  dropped {s.get('live_frames_dropped', '-')}")
PY
}
for round in $(seq "$rounds"); do
  "$scour" run "${args[@]}" --out "$out/plain-$round" 2>/dev/null
  report plain "$out/plain-$round"
  "$scour" run "${args[@]}" --out "$out/idle-$round" --live=127.0.0.1:0 2>/dev/null
  report idle "$out/idle-$round"
  log="$out/stalled-$round.log"
  "$scour" run "${args[@]}" --out "$out/stalled-$round" --live=127.0.0.1:0 --live-wait 60 2>"$log" &
  run=$!
  until grep -q "ws://" "$log" 2>/dev/null; do sleep 0.1; done
  "$python" tools/python/live_client.py stall "$(grep -o 'ws://[0-9.:]*' "$log")" >/dev/null &
  client=$!
  wait "$run"
  kill "$client" 2>/dev/null || true
  report stalled "$out/stalled-$round"
done | tee "$out/all.txt"
python3 - "$out/all.txt" <<'PY'
import statistics, sys
walls = {}
for line in open(sys.argv[1]):
    variant, _, wall = line.split()[:3]
    walls.setdefault(variant, []).append(float(wall))
for variant, w in walls.items():
    print(f"{variant:8} wall time: minimum {min(w):.2f} s, median {statistics.median(w):.2f} s of {len(w)}")
PY

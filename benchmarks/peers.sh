#!/usr/bin/env bash
# Our controller and the peer libraries on the same problem, in one run, each pinned to one core.
#   bash benchmarks/peers.sh [results_dir]
# Needs the peers' virtual environments (once: bash ../shared/bench/peers/setup.sh) and this
# project's .venv (make test or make demo creates it). Prints the harness's table with our rows
# ("biased_mppi (classic)", "biased_mppi (biased)") and the speed-up over the fastest peer per K.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
harness=${PEER_HARNESS:-$here/../shared/bench/peers}
out=${1:-$here/benchmarks/results/$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out"
cpu=${BENCH_CPU:-0}
pin=""; command -v taskset >/dev/null 2>&1 && pin="taskset -c $cpu"
if [ -d "$harness" ]; then
  # run.sh prints the peers' table; we print the combined one below.
  BENCH_CPU=$cpu bash "$harness/run.sh" "$out" >/dev/null || echo "peer harness failed; timing our controller only" >&2
else
  echo "no peer harness at $harness; timing our controller only" >&2
fi
$pin "$here/.venv/bin/biased-mppi" bench --json-file "$out/biased_mppi.json" --cpu "$cpu" >/dev/null
"$here/.venv/bin/python" "$here/benchmarks/compare.py" "$out"

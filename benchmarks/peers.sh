#!/usr/bin/env bash
# Our controller and the peer libraries on the same problem, in one run, each pinned to one core.
#   bash benchmarks/peers.sh [results_dir]
# Needs three things, each checked first (a missing one is one line on stderr, exit 2, nothing written):
#   - the peer harness (bench_*.py, run.sh, setup.sh, summarize.py), which is not part of this repository:
#     it is the shared workspace's bench/peers/, found at ../shared/bench/peers/ beside the checkout, or
#     wherever PEER_HARNESS=DIR points;
#   - the peers' virtual environments (once: bash "$PEER_HARNESS/setup.sh"; where: PEER_VENVS, default
#     ~/.cache/peer-bench);
#   - this project's virtual environment (make test or make demo creates .venv; VENV=DIR for another).
# Prints the harness's table with our rows ("biased_mppi (classic)", "biased_mppi (biased)") and the
# speed-up over the fastest peer per K. `biased-mppi bench` times our controller alone.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
harness=${PEER_HARNESS:-$(dirname "$here")/shared/bench/peers}
venvs=${PEER_VENVS:-$HOME/.cache/peer-bench}
venv=${VENV:-$here/.venv}
fail() { echo "benchmarks/peers.sh: $*" >&2; exit 2; }
[ -f "$harness/run.sh" ] || fail "no peer harness at $harness (no run.sh there): it is not part of this" \
  "repository; point PEER_HARNESS=DIR at a copy of the shared bench/peers/ folder, or time our controller" \
  "alone with 'biased-mppi bench'"
peers=0
for lib in torch jax faran; do [ -x "$venvs/$lib/bin/python" ] && peers=$((peers + 1)); done
[ "$peers" -gt 0 ] || fail "no peer virtual environment under $venvs (torch/, jax/, faran/): build them once" \
  "with 'bash $harness/setup.sh' (PEER_VENVS=DIR for another place)"
[ -x "$venv/bin/biased-mppi" ] || fail "no $venv/bin/biased-mppi: create the project's environment with" \
  "'make test' (or 'make demo'), or set VENV=DIR to one where biased-mppi is installed"
out=${1:-$here/benchmarks/results/$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out"
cpu=${BENCH_CPU:-0}
pin=""; command -v taskset >/dev/null 2>&1 && pin="taskset -c $cpu"
# run.sh prints the peers' table; we print the combined one below (its output is kept in peers.log).
BENCH_CPU=$cpu PEER_VENVS=$venvs bash "$harness/run.sh" "$out" >"$out/peers.log" 2>&1 ||
  fail "the peer harness failed (exit $?): its output is in $out/peers.log"
compgen -G "$out/*.json" >/dev/null || fail "the peer harness wrote no results into $out: see $out/peers.log"
$pin "$venv/bin/biased-mppi" bench --json-file "$out/biased_mppi.json" --cpu "$cpu" >/dev/null
"$venv/bin/python" "$here/benchmarks/compare.py" "$out"

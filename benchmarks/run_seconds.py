"""Build ``src/biased_mppi/paper/data/run_seconds.json`` (``paper.durations``) from campaign
results folders measured on this machine.

    python benchmarks/run_seconds.py [--probe] [--render] EXPERIMENT=FOLDER ...

For every EXPERIMENT=FOLDER (a folder with results.jsonl made with the full preset's options), the
median ``wall_s`` of the runs of every (method, K) cell, and the compilation a cell costs (median over
cells of its first run's wall seconds minus the cell's median). ``--render``: time rendering each
folder from a copy without its replay.npz (so the replayed runs are simulated again, as in a fresh
reproduction); ``--renders-of DIR`` takes them from a reproduction's manifest (render seconds and
its largest K); ``--render-seconds EXPERIMENT=S`` sets them by hand. ``--probe``: measure
``durations.probe()`` (run it on an idle machine). ``--start EXPERIMENT``: a worker's start-up (import,
build the scenario) and each method's setup (its controllers, which no run's ``wall_s`` includes), in a
fresh process, scaled to the table's probe by the probe measured in that process. Entries of
experiments not named are kept from the existing table.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from biased_mppi.paper import durations
from biased_mppi.experiments.store import ResultsStore
from biased_mppi.paper.registry import EXPERIMENTS

TABLE = Path(__file__).resolve().parents[1] / "src" / "biased_mppi" / "paper" / "data" / durations.TABLE


def _results(name: str, folder: Path) -> ResultsStore:
    """The folder's results, read only, with the methods by their current names (``legacy_methods``)."""
    return ResultsStore(folder / "results.jsonl", name, read_only=True, aliases=EXPERIMENTS[name].legacy_methods())


def measure(name: str, folder: Path, render: bool) -> dict:
    store = _results(name, folder)
    header, rows = store.header, store.rows
    cells: dict[tuple, list[float]] = {}
    for r in rows:
        cells.setdefault((r["method"], r["K"]), []).append(float(r["wall_s"]))
    runs: dict[str, dict[str, float]] = {}
    compile_s = []
    for (method, k), walls in sorted(cells.items(), key=lambda kv: (kv[0][0], kv[0][1] or 0)):
        median = statistics.median(walls)
        runs.setdefault(method, {})[str(k or 0)] = round(median, 3)  # K = None (no samples): 0
        if len(walls) > 2:
            compile_s.append(max(0.0, walls[0] - median))
    entry = {"runs": runs, "compile_seconds": round(statistics.median(compile_s), 2) if compile_s else 0.0,
             "counts": {f"{m}/{k}": len(w) for (m, k), w in cells.items()}, "folder": str(folder),
             "options": header.get("options", {})}
    if render:
        with tempfile.TemporaryDirectory() as tmp:
            copy = Path(tmp) / name
            shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("replay.npz", "*.gif", "*.png"))
            t0 = time.perf_counter()
            experiment = EXPERIMENTS[name]
            experiment.render(copy, rows, experiment.build(header.get("options", {})), replay=True,
                              spellings=store.spellings, **experiment.presets["full"].render)
            entry["render_seconds"] = round(time.perf_counter() - t0, 1)
            entry["render_k"] = max((r["K"] or 0) for r in rows)
    return entry


# Run in a fresh process per experiment, as a pool worker starts (one XLA thread): print JSON.
_START = """
import json, os, sys, time
os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
t0 = time.perf_counter()
from biased_mppi.experiments.contract import make_runner
from biased_mppi.paper.registry import EXPERIMENTS
name = sys.argv[1]
experiment = EXPERIMENTS[name]
full = experiment.presets["full"]
scenario = experiment.build(full.options)
start = time.perf_counter() - t0
setup = {}
for method in experiment.methods:
    k = min(full.samples) if scenario.uses_samples(method) else None
    t = time.perf_counter()
    make_runner(scenario, method, k)
    setup[method] = time.perf_counter() - t
from biased_mppi.paper import durations
print(json.dumps({"start": start, "setup": setup, "probe": durations.probe()}))
"""


def measure_start(name: str, probe_seconds: float) -> dict:
    """A worker's start-up (import, build the scenario) and each method's setup (its controllers, built the
    first time a worker meets the method, outside every run's ``wall_s``), measured in a fresh process and
    expressed at the reference machine's speed (times ``probe_seconds`` over the probe measured there)."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _START, name], capture_output=True, text=True, check=True)
    m = json.loads(out.stdout.strip().splitlines()[-1])
    to_reference = probe_seconds / m["probe"]
    print(name, "measured", json.dumps(m))
    return {"start_seconds": round(m["start"] * to_reference, 2),
            "setup_seconds": {method: round(v * to_reference, 2) for method, v in m["setup"].items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="*", help="EXPERIMENT=FOLDER")
    parser.add_argument("--probe", action="store_true")
    parser.add_argument("--render", action="store_true")
    parser.add_argument("--renders-of", type=Path, metavar="DIR",
                        help="take every experiment's render seconds from the reproduction in DIR (its "
                             "reproduction.json; run it on an idle machine)")
    parser.add_argument("--render-seconds", action="append", default=[], metavar="EXPERIMENT=S",
                        help="set an experiment's render seconds (e.g. computed from its replay's step time when "
                             "the folder has no runs at the full preset's largest K yet)")
    parser.add_argument("--start", action="append", default=[], metavar="EXPERIMENT",
                        help="measure the experiment's worker start-up and per-method setup (a fresh process), "
                             "scaled to the table's probe by the probe measured in that process")
    args = parser.parse_args()
    table = json.loads(TABLE.read_text()) if TABLE.is_file() else {"experiments": {}}
    if args.probe:
        # fresh processes: one process's repeated probes agree better with each other than with another's
        import subprocess
        import sys

        code = "from biased_mppi.paper import durations; print(durations.probe())"
        runs = [float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                     check=True).stdout.split()[-1]) for _ in range(5)]
        print("probe", runs)
        table["probe_seconds"] = round(statistics.median(runs), 5)
    for item in args.folders:
        name, folder = item.split("=", 1)
        old = table["experiments"].get(name, {})
        entry = measure(name, Path(folder), args.render)
        for key in ("render_seconds", "render_k", "render_note", "start_seconds", "setup_seconds", "start_note"):
            if key not in entry and key in old:
                entry[key] = old[key]
        table["experiments"][name] = entry
        print(name, json.dumps(entry["runs"]), "compile", entry["compile_seconds"], "render",
              entry.get("render_seconds"))
    if args.renders_of:
        manifest = json.loads((args.renders_of / "reproduction.json").read_text())
        for name, done in manifest["experiments"].items():
            if name in table["experiments"] and "render_seconds" in done:
                entry = table["experiments"][name]
                entry.update(render_seconds=float(done["render_seconds"]), render_k=max(done["samples"]),
                             render_note=f"measured rendering the {done['preset']} reproduction")
    for name in args.start:
        entry = table["experiments"][name]
        entry.update(measure_start(name, table["probe_seconds"]))
        entry["start_note"] = (f"measured in a fresh process on {time.strftime('%Y-%m-%d')}, scaled by the probe "
                               "measured in that process")
    for item in args.render_seconds:
        name, seconds = item.split("=", 1)
        table["experiments"][name]["render_seconds"] = float(seconds)  # the figures alone: no replay in it
        table["experiments"][name].pop("render_k", None)
        table["experiments"][name]["render_note"] = "the figures' seconds, set by hand (not measured)"
    TABLE.parent.mkdir(parents=True, exist_ok=True)
    TABLE.write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
    print(f"wrote {TABLE}")


if __name__ == "__main__":
    main()

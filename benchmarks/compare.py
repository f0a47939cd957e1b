"""Table of a peers.sh results folder: median ms per step per library and K, and our speed-up.

    python benchmarks/compare.py RESULTS_DIR [--markdown]
Reads every *.json written by the peer harness (common.report format) and by
``biased-mppi bench --json-file``. The ratio is fastest peer / ours for each K (higher is better).
"""

import glob
import json
import os
import sys


def load(folder):
    cells = {}
    for path in sorted(glob.glob(os.path.join(folder, "*.json"))):
        with open(path) as f:
            data = json.load(f)
        for r in data["rows"]:
            tag = r.get("mode") or r.get("backend") or r.get("impl") or ""
            name = data["lib"] + (f" ({tag})" if tag else "")
            cells.setdefault(name, {})[r["K"]] = r["median_ms"]
    return cells


def main():
    folder = sys.argv[1]
    cells = load(folder)
    ks = sorted({k for row in cells.values() for k in row})
    ours = {n: v for n, v in cells.items() if n.startswith("biased_mppi")}
    peers = {n: v for n, v in cells.items() if not n.startswith("biased_mppi") and not n.startswith("reference")}
    lines = ["| library (mode) | " + " | ".join(f"K={k}" for k in ks) + " |", "|---" * (len(ks) + 1) + "|"]
    for name, row in cells.items():
        lines.append(f"| {name} | " + " | ".join(f"{row[k]:.3f}" if k in row else "-" for k in ks) + " |")
    for name, row in ours.items():
        ratios = []
        for k in ks:
            best = min((v[k] for v in peers.values() if k in v), default=None)
            ratios.append(f"{best / row[k]:.2f}x" if best and k in row else "-")
        lines.append(f"| speed-up of {name} over the fastest peer | " + " | ".join(ratios) + " |")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""Render the crossing experiment's folder: table.md (Table I beside the paper's), crossing.png (the
paper's crossing figure) and run_<method>.gif.

table.md: per K and method, collisions and runs with a rule violation over all runs ("n/N"), the
time to arrival and the distance travelled as mean +- standard deviation over the successful runs
(the paper's "metrics are reported for successful runs"; its +- is read as a standard deviation),
each beside the paper's number; then one-sided Fisher exact tests (Biased-IA-MPPI has fewer
collisions / violations) and the campaign's median [IQR] summary.

crossing.png and the GIFs replay one seed with both methods at the largest K both have runs at: the
lowest seed where IA-MPPI collides or breaks a rule and Biased-IA-MPPI does neither, else the
lowest seed where IA-MPPI does, else the first. The replayed records are saved in replay.npz
(``reports.replay``), so ``biased-mppi report`` redraws the figures without simulating. The figure
shows three instants per method: when the right-of-way rule first applies, the closest approach, and
3 s later; each with both vessels' hulls, trails, own plans (solid), their predictions of the other
(dashed), the true local goals (circles) and the estimated goals (dots).

Methods are named by id (``ia-mppi``, ``biased``), or as a folder written before the rename names them
(``spellings``: ``run_classic.gif``, ``classic`` in the summary).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from biased_mppi.paper.reports.replay import REPLAY_FILE, replay_key, replayed_runs
from biased_mppi.paper.reports.stats import contrast_seed, finite, markdown_table, shown_k
from biased_mppi.paper.scenarios.crossing import GOALS, METRICS, RATE_METRICS, CrossingScenario
from biased_mppi.paper.scenarios.vessel_base import hulls_overlap

__all__ = ["render", "compare", "table_one", "choose_seed", "replay_run", "PAPER_TABLE_I"]

# Paper Table I (50 runs): collisions, runs with rule violations, time to arrival [s] mean, std,
# distance travelled [m] mean, std (successful runs).
PAPER_TABLE_I = {
    50: {"ia-mppi": (4, 9, 16.41, 10.10, 21.89, 8.433), "biased": (0, 0, 17.64, 3.128, 19.13, 2.466)},
    200: {"ia-mppi": (10, 4, 12.77, 9.323, 19.99, 10.16), "biased": (0, 0, 12.66, 1.902, 18.07, 2.012)},
    500: {"ia-mppi": (7, 11, 11.02, 2.731, 18.70, 3.518), "biased": (0, 0, 11.43, 1.541, 17.58, 1.880)},
    1000: {"ia-mppi": (10, 15, 11.78, 3.823, 19.31, 3.539), "biased": (0, 0, 11.00, 1.309, 17.35, 1.625)},
    2000: {"ia-mppi": (7, 15, 11.10, 4.101, 19.72, 5.038), "biased": (0, 0, 10.68, 1.245, 17.27, 1.716)},
}
METHOD_ORDER = ("ia-mppi", "biased")
REPLAY_ARRAYS = ("states", "planned", "estimated_goals")
TITLES = {"ia-mppi": "IA-MPPI", "biased": "Biased-IA-MPPI"}


def _fisher_less(a: tuple[int, int], b: tuple[int, int]) -> float:
    from scipy.stats import fisher_exact

    (x, n), (y, m) = a, b
    return float(fisher_exact([[x, n - x], [y, m - y]], alternative="less").pvalue)


def _mean_std(values) -> str:
    v = finite(values)
    if not v.size:
        return "-"
    return f"{v.mean():.2f} +- {v.std(ddof=1) if v.size > 1 else 0.0:.2f}"


def table_one(rows: list[dict]) -> str:
    """Markdown Table I, ours beside the paper's."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["K"], r["method"]), []).append(r)
    head = ["K", "method", "collisions", "(paper)", "runs with rule violations", "(paper)",
            "time to arrival [s]", "(paper)", "distance travelled [m]", "(paper)", "successful"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    tests = []
    for k in sorted({key[0] for key in groups}):
        for method in [m for m in METHOD_ORDER if (k, m) in groups]:
            g = groups[(k, method)]
            ok = [r for r in g if r["success"]]
            paper = PAPER_TABLE_I.get(k, {}).get(method)
            cells = [str(k), TITLES.get(method, method), f"{sum(r['collision'] for r in g)}/{len(g)}",
                     f"{paper[0]}/50" if paper else "-", f"{sum(r['rule_violation'] for r in g)}/{len(g)}",
                     f"{paper[1]}/50" if paper else "-", _mean_std([r["time_to_arrival"] for r in ok]),
                     f"{paper[2]:.2f} +- {paper[3]:.2f}" if paper else "-",
                     _mean_std([r["distance_travelled"] for r in ok]),
                     f"{paper[4]:.2f} +- {paper[5]:.2f}" if paper else "-", f"{len(ok)}/{len(g)}"]
            lines.append("| " + " | ".join(cells) + " |")
        if (k, "biased") in groups and (k, "ia-mppi") in groups:
            b, c = groups[(k, "biased")], groups[(k, "ia-mppi")]
            parts = []
            for metric in ("collision", "rule_violation"):
                p = _fisher_less((sum(r[metric] for r in b), len(b)), (sum(r[metric] for r in c), len(c)))
                parts.append(f"{metric}: p = {p:.2g}")
            tests.append(f"- K = {k}: one-sided Fisher exact tests, H1: Biased-IA-MPPI fewer than IA-MPPI: "
                         + "; ".join(parts))
    return "\n".join(lines + ([""] + tests if tests else []))


def choose_seed(rows: list[dict]) -> int:
    """The lowest seed where IA-MPPI fails and Biased-IA-MPPI does not (see ``contrast_seed``)."""
    return contrast_seed(rows, lambda r: r["collision"] or r["rule_violation"], baseline="ia-mppi")


def replay_run(scenario: CrossingScenario, method: str, num_samples: int, seed: int) -> dict:
    """Re-run one episode with every planner's plan recorded (deterministic given the seed)."""
    _, run = scenario.episode_fn(method, num_samples, record_plans=True)
    rec = run(seed)
    metrics = scenario.metrics(rec)
    poses = rec.states.reshape(len(rec.states), 2, 6)[:, :, :3]
    hits = np.flatnonzero(hulls_overlap(poses[:, 0], poses[:, 1]))
    collision_step = int(hits[0]) if hits.size else None
    n = len(rec.controls)
    flagged = np.flatnonzero(rec.priority.any(axis=(1, 2)))
    first = int(flagged[0]) if flagged.size else min(30, n - 1)
    dist = np.linalg.norm(poses[:-1, 0, :2] - poses[:-1, 1, :2], axis=1)
    closest = int(np.argmin(dist))
    if closest <= first:
        first = max(0, closest - 20)
    steps = sorted({first, closest, min(closest + 30, n - 1)})
    return dict(method=method, seed=seed, K=num_samples, states=rec.states, planned=rec.planned_states,
                estimated_goals=rec.estimated_goals, steps=steps, metrics=metrics, collision_step=collision_step)


def render(out: Path, rows: list[dict], scenario: CrossingScenario | None = None, replay: bool = True,
           frames: int = 50, spellings: dict[str, str] | None = None) -> dict[str, Path]:
    """Write the table and figures of ``rows`` into ``out``; returns what was written. spellings: {method:
    the name the folder's results file gives it} (module docstring)."""
    from biased_mppi.paper.plotting.vessels import METHOD_TITLES, animate_crossing, crossing_figure

    out = Path(out)
    spellings = spellings or {}
    scenario = scenario or CrossingScenario()
    written = {}
    sampler, plan_filter = scenario.sampler_and_filter()
    costs = scenario.describe_costs()  # the weights as the runs record them
    header = (
        "# Crossing (paper Sec. V-A, Table I), two simulated quarter-scale Roboats\n\n"
        "Collision: the 0.90 m x 0.45 m hulls overlap (checked 10 times per control period). Rule violation: "
        "the give-way vessel crosses the stand-on vessel's path less than 6 m ahead of it (the planners' give-way "
        "term), or a head-on encounter with the other on the starboard side. Collisions and violations are "
        "counted over all runs; time to arrival (both within 0.5 m of their goals) and distance travelled "
        "(mean per vessel) are mean +- std over the successful runs (arrived, no collision). The paper's "
        "numbers are from 50 runs per K with its own vessel simulator.\n\n"
        f"Both methods ran with: sampling stages `{scenario.stages}`, noise `{scenario.sampling}` "
        f"({sampler!r}, plan filter {plan_filter!r}), costs `{scenario.costs}` "
        f"({costs['weights']}; {costs['geometry']}). "
        "Where this differs from the paper and the authors' code, and why: `docs/deviations.md`; how the "
        "sampling was chosen: `docs/vessels.md`.\n\n"
    )
    summary = markdown_table(rows, METRICS, RATE_METRICS, spellings=spellings)
    (out / "table.md").write_text(header + table_one(rows) + "\n\nMedian [IQR] over all runs:\n\n" + summary + "\n")
    written["table"] = out / "table.md"
    methods = [m for m in METHOD_ORDER if any(r["method"] == m for r in rows)]
    seed, k = (choose_seed(rows), shown_k(rows, methods)) if rows else (0, 0)
    runs, replayed = replayed_runs(out, methods, lambda m: replay_run(scenario, m, k, seed), REPLAY_ARRAYS,
                                   half=("planned",), replay=replay, spellings=spellings,
                                   keys={m: replay_key(rows, m, k, seed) for m in methods})
    if runs is None:
        return written
    seed, k = runs[0]["seed"], runs[0]["K"]
    if replayed:
        written["replay"] = out / REPLAY_FILE
    crossing_figure(out / "crossing.png", runs, GOALS,
                    title=f"Crossing, seed {seed}, K = {k}: vessel 0 (orange) must give way to vessel 1 (blue).\n"
                          "Solid: a vessel's own plan; dashed: its prediction of the other; circles: true local goals; "
                          "dots: estimated goals")
    written["crossing"] = out / "crossing.png"
    for r in runs:
        name = spellings.get(r["method"], r["method"])
        path = out / f"run_{name}.gif"
        animate_crossing(path, r["states"], r["planned"], r["estimated_goals"], GOALS,
                         title=f"{METHOD_TITLES.get(r['method'], r['method'])}, seed {seed}, K = {k}", frames=frames,
                         collision_step=r["collision_step"])
        written[f"run_{name}"] = path
    return written


# ---------------------------------------------------------------------- beside the paper
def compare(rows: list[dict], spellings: dict[str, str] | None = None) -> str:
    """Ours beside the paper's Table I: collisions and runs with rule violations per K and method, the
    paper's counts of 50 beside them (Markdown), then a one-line verdict; methods named as the folder names them."""
    b, c = ((spellings or {}).get(m, m) for m in ("biased", "ia-mppi"))  # as the folder names them
    lines = [f"| K | collisions: {b} | {c} | paper (of 50): {b}, {c} | rule violations: {b} | {c} "
             f"| paper (of 50): {b}, {c} |", "|---|---|---|---|---|---|---|"]
    for k in sorted({r["K"] for r in rows}):
        cells = []
        for i, metric in enumerate(("collision", "rule_violation")):
            for m in ("biased", "ia-mppi"):
                g = [r for r in rows if r["method"] == m and r["K"] == k]
                cells.append(f"{sum(bool(r[metric]) for r in g)}/{len(g)}" if g else "-")
            paper = PAPER_TABLE_I.get(k)
            cells.append(f"{paper['biased'][i]}, {paper['ia-mppi'][i]}" if paper else "-")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return ("Ours beside the paper's Table I (time and distance are in our table below):\n\n" + "\n".join(lines)
            + "\n\n" + _verdict_crossing(rows))


def _median_arrival(rows, method, k):
    t = [r["time_to_arrival"] for r in rows if r["method"] == method and r["K"] == k and r.get("success")]
    return float(np.median(t)) if t else float("nan")


def _verdict_crossing(rows) -> str:
    """One line: the paper's claims (Biased-IA-MPPI never collides nor breaks a rule, IA-MPPI does; arrival)
    measured on ``rows``."""
    n = {m: [r for r in rows if r["method"] == m] for m in ("biased", "ia-mppi")}
    if not n["biased"] or not n["ia-mppi"]:
        return "Ours: both methods are needed for a verdict."

    def count(m, metric):
        return sum(bool(r[metric]) for r in n[m])

    ks = sorted({r["K"] for r in n["biased"]} & {r["K"] for r in n["ia-mppi"]})
    sooner = [k for k in ks if _median_arrival(rows, "biased", k) <= _median_arrival(rows, "ia-mppi", k)]
    return (f"Ours: Biased-IA-MPPI collided in {count('biased', 'collision')} and broke a rule in "
            f"{count('biased', 'rule_violation')} of {len(n['biased'])} runs, IA-MPPI in "
            f"{count('ia-mppi', 'collision')} and {count('ia-mppi', 'rule_violation')} of {len(n['ia-mppi'])} "
            f"(the paper: 0 and 0 of 250 against 38 and 54 of 250); Biased-IA-MPPI's median arrival is no later "
            f"than IA-MPPI's at {len(sooner)} of {len(ks)} K values.")

"""The two-vessel crossing (Sec. V-A): its entry, Table I beside ours."""

from __future__ import annotations

from biased_mppi.paper.registry.base import VESSEL_OPTIONS, Experiment, Preset, forwarded, imported, register


def _compare_crossing(rows, spellings=None):
    from biased_mppi.paper.reports.crossing import PAPER_TABLE_I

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
    import numpy as np  # here, not at the top: the CLI's --help imports this module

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


register(Experiment(
    name="crossing", title="Two vessels crossing (Biased-IA-MPPI vs IA-MPPI)", where="Sec. V-A, Table I",
    paper_numbers="50 runs per K (K = 50, 200, 500, 1000, 2000): Biased-IA-MPPI 0 collisions and 0 runs with rule "
                  "violations at every K; IA-MPPI 4-10 collisions and 4-15 runs with violations; Biased travels less "
                  "distance (17.3-19.1 m vs 18.7-21.9 m) with a lower variance of the arrival time.",
    scenario=imported("biased_mppi.paper.scenarios.crossing:CrossingScenario"), methods=("biased", "ia-mppi"),
    summary="The paper's two-vessel crossing (Sec. V-A): campaign, Table I beside the paper's, the crossing figure "
            "and one GIF per method.",
    methods_help="biased (Biased-IA-MPPI), ia-mppi (IA-MPPI: Gaussian samples only, the same weighting; formerly "
                 "classic).",
    options=VESSEL_OPTIONS, frames=50,
    presets={
        "tiny": Preset(1, (16,), {"num_steps": 50}, {"frames": 4}),
        "quick": Preset(10, (50, 200, 500), {}, {"frames": 40}),
        "full": Preset(50, (50, 200, 500, 1000, 2000), {}, {"frames": 50}),
    },
    render=forwarded("biased_mppi.paper.reports.crossing:render"), compare=_compare_crossing,
    figures=(("crossing.png", "One seed with both methods at the largest K: three instants each (the paper's "
                              "crossing figure)."),
             ("run_biased.gif", "Biased-IA-MPPI, the replayed run."),
             ("run_ia-mppi.gif", "IA-MPPI, the same seed.")),
))

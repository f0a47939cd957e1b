"""Four vessels in an urban canal (Sec. V-B): its entry, Table II beside ours."""

from __future__ import annotations

from biased_mppi.paper.registry.base import (VESSEL_OPTIONS, Experiment, Option, Preset, choices_of, forwarded, imported,
                                             register)


def _compare_canal(rows, spellings=None):
    from biased_mppi.paper.reports.canal import COLUMNS, PAPER_TABLE_II

    lines = ["| K | method | successes | deadlocks | collisions | runs with rule violations "
             "| paper (of 50): S, D, C, V |", "|---|---|---|---|---|---|---|"]
    for k in sorted({r["K"] for r in rows}):
        for m in ("ia-mppi", "biased"):
            g = [r for r in rows if r["method"] == m and r["K"] == k]
            if not g:
                continue
            cells = [f"{sum(bool(r[c]) for r in g)}/{len(g)}" for c in COLUMNS]
            paper = PAPER_TABLE_II.get(k, {}).get(m)
            name = (spellings or {}).get(m, m)  # as the folder names it
            lines.append(f"| {k} | {name} | " + " | ".join(cells)
                         + f" | {', '.join(map(str, paper)) if paper else '-'} |")
    return ("Ours beside the paper's Table II (travel distance and time are in our table below):\n\n"
            + "\n".join(lines) + "\n\n" + _verdict_canal(rows))


def _verdict_canal(rows) -> str:
    """One line: the paper's claim (Biased-IA-MPPI succeeds more often than IA-MPPI at every K, with fewer
    collisions) measured on ``rows``."""
    ks = sorted({r["K"] for r in rows if r["method"] == "biased"} & {r["K"] for r in rows if r["method"] == "ia-mppi"})
    if not ks:
        return "Ours: both methods are needed for a verdict."
    group = {m: [r for r in rows if r["method"] == m and r["K"] in ks] for m in ("biased", "ia-mppi")}

    def count(m, metric, k=None):
        return sum(bool(r[metric]) for r in group[m] if k is None or r["K"] == k)

    more = [k for k in ks if count("biased", "success", k) > count("ia-mppi", "success", k)]
    return (f"Ours: Biased-IA-MPPI succeeded in more runs than IA-MPPI at {len(more)} of {len(ks)} K values "
            f"({count('biased', 'success')} of {len(group['biased'])} runs against {count('ia-mppi', 'success')} of "
            f"{len(group['ia-mppi'])}), with {count('biased', 'collision')} collisions against "
            f"{count('ia-mppi', 'collision')} (the paper: more at every K, 234 against 216 of 250, with 0-3 "
            f"collisions per K against 3-16).")


def _canal_steps(seconds: float) -> dict:
    from biased_mppi.paper.scenarios.canal import CHUNK, CanalScenario

    steps = max(CHUNK, int(round(seconds * 10 / CHUNK)) * CHUNK)
    return {"num_steps": steps} if steps != CanalScenario.num_steps else {}


register(Experiment(
    name="canal", title="Four vessels in an urban canal (Herengracht)", where="Sec. V-B, Table II",
    paper_numbers="50 runs per K: Biased 40/46/49/50/49 successes at K = 50/200/500/1000/2000 vs 34/43/47/45/47 for "
                  "IA-MPPI; Biased has 10 deadlocks at K = 50 (conservative) and 0-3 collisions vs 3-16.",
    scenario=imported("biased_mppi.paper.scenarios.canal:CanalScenario"), methods=("biased", "ia-mppi"),
    summary="Four vessels in an urban canal (Sec. V-B): campaign, Table II beside the paper's, the travel distance / "
            "time box plots, a map figure with one run's trajectories and one GIF per method.",
    methods_help="biased (Biased-IA-MPPI), ia-mppi (IA-MPPI: Gaussian samples only, the same weighting; formerly "
                 "classic), "
                 "biased-no-learned (the ablation: Biased-IA-MPPI without the learned ancillary).",
    options=(Option("learned", bool, True, "Give Biased-IA-MPPI the learned ancillary (the trajectory predictor "
                                           "tracked by H-infinity); --no-learned: only the crossing's four.",
                    to_options=lambda v: {} if v else {"learned": False}),
             Option("predictor", str, None, "The learned ancillary's shipped weights: v2 (route-conditioned) or v3 "
                                            "(interaction-aware, trained on goal-directed episodes); default: the "
                                            "scenario's (docs/predictor.md).", choices=choices_of("biased_mppi.predictors.trajectory:SHIPPED")),
             Option("time_limit", float, 120.0, "Seconds per run before it counts as a deadlock.",
                    to_options=_canal_steps, minimum=1.0),
             *VESSEL_OPTIONS),
    presets={
        "tiny": Preset(1, (16,), {"num_steps": 50, "horizon": 20}, {"frames": 4}),
        "quick": Preset(4, (50,), {}, {"frames": 40}),
        "full": Preset(50, (50, 200, 500, 1000, 2000), {}, {"frames": 60}),
    },
    render=forwarded("biased_mppi.paper.reports.canal:render"), compare=_compare_canal,
    missing_figures={"boxplots.png": "no seed succeeded with both methods at the same K"},
    figures=(("boxplots.png", "Travel distance per vessel and time until all arrived, over the runs that "
                              "succeeded with both methods (the paper's travel figure)."),
             ("canal.png", "The stand-in map with one seed's trajectories, both methods at the largest K."),
             ("run_biased.gif", "Biased-IA-MPPI, the replayed run."),
             ("run_ia-mppi.gif", "IA-MPPI, the same seed.")),
))

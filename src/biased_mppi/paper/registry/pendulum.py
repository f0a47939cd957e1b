"""The rotary-pendulum experiment (Sec. IV): its entry, the paper's claim beside ours."""

from __future__ import annotations

import math

from biased_mppi.paper.registry.base import Experiment, Option, Preset, forwarded, imported, register


def _median(rows, method, k, metric):
    import numpy as np  # here, not at the top: the CLI's --help imports this module

    v = np.asarray([r[metric] for r in rows if r["method"] == method and r["K"] == k], float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


def _compare_pendulum(rows, spellings=None):
    ks = sorted({r["K"] for r in rows if r["K"] is not None and r["method"] == "biased"})
    has = {r["method"] for r in rows}
    ours, mppi, switching = ((spellings or {}).get(m, m) for m in ("biased", "mppi", "switching"))  # the folder's names
    lines = [f"| K | {ours} | {mppi} | {switching} | {ours} lowest (paper: yes) |", "|---|---|---|---|---|"]
    held = []
    for k in ks:
        b, c = _median(rows, "biased", k, "total_cost"), _median(rows, "mppi", k, "total_cost")
        s = _median(rows, "switching", None, "total_cost")
        others = [x for m, x in (("mppi", c), ("switching", s)) if m in has]
        lowest = bool(others) and all(b < x for x in others if not math.isnan(x))
        held.append(lowest)
        cell = lambda x: "-" if math.isnan(x) else f"{x:.0f}"  # noqa: E731
        lines.append(f"| {k} | {cell(b)} | {cell(c)} | {cell(s)} | {'yes' if lowest else 'no'} |")
    verdict = (f"Ours: Biased-MPPI has the lowest median total cost at {sum(held)} of {len(held)} K values."
               if held else "Ours: no Biased-MPPI runs.")
    return "Median total cost per method and K:\n\n" + "\n".join(lines) + "\n\n" + verdict


register(Experiment(
    name="pendulum", title="Rotary inverted pendulum (QUBE-Servo 2): swing-up and tracking", where="Sec. IV, Figs. 5-6",
    paper_numbers="Biased-MPPI has a lower total cost than both MPPI and the switching controller for every K "
                  "(50 runs per K; K = 50, 100, 200, 500, 1000; box plots of total cost and effort).",
    scenario=imported("biased_mppi.paper.scenarios.qube:QubeScenario"), methods=("biased", "mppi", "switching"),
    summary="The paper's rotary-pendulum experiment (Sec. IV): campaign, table, box plots and Fig. 6.",
    methods_help="biased (Biased-MPPI), mppi (MPPI with Gaussian samples only, the paper's weighting; formerly "
                 "classic), switching (the energy / LQR / LQI switching controller, no samples).",
    options=(Option("steps", int, 250, "Steps per episode (250 = 5 s at 50 Hz).",
                    to_options=lambda v: {"num_steps": v}, minimum=1),),
    presets={
        "tiny": Preset(1, (16,), {"num_steps": 30}),
        "quick": Preset(20, (50, 200, 1000), {"num_steps": 250}),
        "full": Preset(50, (50, 100, 200, 500, 1000), {"num_steps": 250}),
    },
    render=forwarded("biased_mppi.paper.reports.pendulum:render"), compare=_compare_pendulum,
    figures=(("boxplots.png", "Total cost and total effort per method and K (the paper's Fig. 5)."),
             ("influence.png", "One Biased-MPPI episode: samples, plan and the most influential ancillary "
                               "controller at three instants (the paper's Fig. 6).")),
))

"""Render the pendulum experiment's folder: table.md, boxplots.png, influence.png.

Fig. 6 (influence.png) replays one Biased-MPPI episode (seed 0, the largest K in the results, or
``episode_samples``) with every sample recorded at three instants: the first step at which each
ancillary controller (EBC, LQR, LQI) is the most influential one. The replay data are saved next to
the figure (influence.npz) so that re-rendering needs no simulation.

Methods are named by id (``biased``, ``mppi``, ``switching``), or as a folder written before the rename
names them (``spellings``: ``classic`` in the tables and the box plots' legends).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from biased_mppi.paper.plotting.campaign import box_plots
from biased_mppi.paper.plotting.pendulum import influence_figure
from biased_mppi.paper.reports.stats import markdown_table
from biased_mppi.paper.scenarios.qube import METRICS, RATE_METRICS, QubeScenario

__all__ = ["render", "compare", "influence_data"]

LABELS = {"total_cost": "total cost  sum C_p", "total_effort": "total effort  sum |u| [V]"}


def influence_data(scenario: QubeScenario, num_samples: int, seed: int = 0) -> dict:
    """Run one Biased-MPPI episode and replay three instants with all samples recorded."""
    import jax


    ctrl, run = scenario.episode_fn("biased", num_samples)
    ep = run(seed)
    shares = np.asarray(ep.shares)[:, : ctrl.num_ancillary]  # [N, J]
    steps = []
    for j in range(ctrl.num_ancillary):  # the step where each ancillary controller leads most clearly
        leads = shares.argmax(axis=1) == j
        if leads.any() and shares[leads, j].max() > 0.01:
            steps.append(int(np.flatnonzero(leads)[np.argmax(shares[leads, j])]))
    for fallback in (5, 20, 50):  # fewer than three leaders: fill with instants of the transient
        if len(set(steps)) >= 3:
            break
        steps.append(fallback)
    steps = sorted(set(steps))[:3]
    recorder = ctrl.recording()
    snaps = {"steps": np.array(steps)}
    samples, plans, share_list, anc = [], [], [], []
    for k in steps:
        cstate = jax.tree.map(lambda a: a[k], ep.controller_states)
        _, _, info = recorder.step(cstate, ep.states[k])
        controls = np.asarray(info.sampled_controls[:, :, 0])
        order = np.argsort(np.asarray(info.costs))[:200]  # the 200 best samples are plenty to see
        samples.append(controls[order])
        plans.append(np.asarray(info.plan[:, 0]))
        share_list.append(np.asarray(info.shares[: ctrl.num_ancillary]))
        anc.append(controls[: ctrl.num_ancillary])
    snaps.update(samples=np.stack(samples), plans=np.stack(plans), shares=np.stack(share_list),
                 ancillary=np.stack(anc), states=np.asarray(ep.states), controls=np.asarray(ep.controls),
                 names=np.array(ctrl.source_names[: ctrl.num_ancillary]), K=num_samples, seed=seed)
    return snaps


def render(out: Path, rows: list[dict], scenario: QubeScenario | None = None, replay: bool = True,
           frames: int | None = None, episode_samples: int | None = None,
           spellings: dict[str, str] | None = None) -> dict[str, Path]:
    """Write the table and figures of ``rows`` into ``out``; returns what was written. ``replay``: re-run the
    one episode Fig. 6 shows when its saved data are missing; ``frames``: unused (no animation); spellings:
    {method: the name the folder's results file gives it} (module docstring)."""
    out = Path(out)
    written = {}
    methods = [m for m in ("biased", "mppi", "switching") if any(r["method"] == m for r in rows)]
    ks = sorted({r["K"] for r in rows if r["K"] is not None})
    table = markdown_table(rows, METRICS, RATE_METRICS, test_metric="total_cost", method="biased",
                           baselines=[m for m in methods if m != "biased"], samples=ks, spellings=spellings)
    header = ("# Rotary pendulum (QUBE-Servo 2) swing-up and tracking\n\n"
              "Per method and K: median [IQR] over the runs. swung_up: |alpha| < 0.1 rad during the whole last "
              "second. upright_time: seconds until |alpha| < 0.2 rad for the rest of the episode.\n\n")
    (out / "table.md").write_text(header + table + "\n")
    written["table"] = out / "table.md"
    box_plots(out / "boxplots.png", rows, ["total_cost", "total_effort"], LABELS, methods, log=("total_cost",),
              names=spellings)
    written["boxplots"] = out / "boxplots.png"
    npz = out / "influence.npz"
    if npz.exists():
        data = dict(np.load(npz, allow_pickle=False))
    elif replay and "biased" in methods and ks:
        k_fig = episode_samples or min(ks, key=lambda k: abs(k - 200))
        data = influence_data(scenario or QubeScenario(), k_fig)
        np.savez(npz, **data)
    else:
        return written
    snaps = [dict(step=int(k), samples=data["samples"][i], plan=data["plans"][i], shares=data["shares"][i],
                  ancillary=data["ancillary"][i]) for i, k in enumerate(data["steps"])]
    influence_figure(out / "influence.png", 0.02, data["states"], data["controls"], snaps,
                     [str(n) for n in data["names"]],
                     title=f"Biased-MPPI, K = {int(data['K'])}, seed {int(data['seed'])}: samples (grey), "
                           "planned input (blue), most influential ancillary controller (dashed)")
    written["influence"] = out / "influence.png"
    return written


# ---------------------------------------------------------------------- beside the paper
def _median(rows, method, k, metric):
    v = np.asarray([r[metric] for r in rows if r["method"] == method and r["K"] == k], float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


def compare(rows: list[dict], spellings: dict[str, str] | None = None) -> str:
    """The paper's claim (Biased-MPPI has the lowest total cost at every K) beside ours: the median total cost
    per method and K (Markdown), then a one-line verdict; methods named as the folder names them."""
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

"""Figures of the multi-vessel experiments: the paper's crossing figure (snapshots of one run with each
vessel's own plan, its prediction of the other, and the goals it estimates) and an animation of a run.

Shapes (A vessels, N steps, T horizon): states [N + 1, A*6] (vessel-major, [x, y, psi, u, v, r]);
planned [N, A, T + 1, A*6] (planner a's joint plan rolled out); estimated_goals [N, A, A, 2]
(planner a's goal of vessel b); goals [A, 2] the true local goals.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from biased_mppi.models.roboat import LENGTH, WIDTH  # noqa: E402

__all__ = ["draw_crossing", "crossing_figure", "animate_crossing", "hull_outline", "VESSEL_COLOURS", "METHOD_TITLES"]

VESSEL_COLOURS = ("tab:orange", "tab:blue", "tab:green", "tab:purple")
METHOD_TITLES = {"ia-mppi": "IA-MPPI", "biased": "Biased-IA-MPPI"}


def hull_outline(pose, length=LENGTH, width=WIDTH):
    """Corners [5, 2] of a pointed hull outline (for drawing) at pose (x, y, psi) [m, m, rad]."""
    x, y, psi = pose
    local = np.array([[-0.5, -0.5], [0.3, -0.5], [0.5, 0.0], [0.3, 0.5], [-0.5, 0.5]]) * [length, width]
    c, s = np.cos(psi), np.sin(psi)
    return local @ np.array([[c, s], [-s, c]]) + [x, y]


def draw_crossing(ax, states, k, planned, estimated_goals, goals, limits, collided=False, labels=True):
    """One snapshot at step k: trails, hulls, both planners' plans and predictions, goals."""
    a_count = goals.shape[0]
    s = states.reshape(len(states), a_count, 6)
    for a in range(a_count):
        colour = VESSEL_COLOURS[a % len(VESSEL_COLOURS)]
        ax.plot(s[: k + 1, a, 0], s[: k + 1, a, 1], color=colour, lw=1.0, alpha=0.6)
        ax.add_patch(Circle(goals[a], 0.5, facecolor="none", edgecolor=colour, lw=1.8, zorder=4))
        face = "tab:red" if collided else colour
        ax.add_patch(Polygon(hull_outline(s[k, a, :3]), closed=True, facecolor=face, edgecolor="k", lw=0.8, zorder=6))
        if planned is not None and k < len(planned):
            plan = planned[k, a].reshape(planned.shape[2], a_count, 6)
            for b in range(a_count):
                own = a == b
                label = (f"vessel {a}: own plan" if own else f"vessel {a}: prediction of {b}") if labels else None
                ax.plot(plan[:, b, 0], plan[:, b, 1], color=colour, lw=1.8 if own else 1.2, ls="-" if own else "--",
                        alpha=0.9, zorder=5, label=label)
        if estimated_goals is not None and k < len(estimated_goals):
            for b in range(a_count):
                if b != a:
                    ax.plot(*estimated_goals[k, a, b], "o", color=colour, ms=4, zorder=7,
                            label=f"vessel {a}'s estimate of {b}'s goal" if labels else None)
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)


def _limits(goals, states):
    s = states.reshape(len(states), goals.shape[0], 6)
    lo = np.minimum(goals.min(axis=0), s[:, :, :2].min(axis=(0, 1))) - 1.5
    hi = np.maximum(goals.max(axis=0), s[:, :, :2].max(axis=(0, 1))) + 1.5
    return (lo[0], hi[0]), (lo[1], hi[1])


def crossing_figure(path, runs, goals, title=""):
    """One row per run: runs = list of dict(method, seed, K, states, planned, estimated_goals,
    steps (snapshot indices), metrics). The paper's Fig. 4 in its layout: snapshots left to right."""
    rows = len(runs)
    cols = max(len(r["steps"]) for r in runs)
    fig, axes = plt.subplots(rows, cols, figsize=(3.8 * cols, 3.9 * rows), squeeze=False, constrained_layout=True)
    limits = _limits(goals, np.concatenate([r["states"] for r in runs]))
    for row, r in zip(axes, runs):
        m = r["metrics"]
        outcome = ("collision" if m["collision"] else "no collision") + (", rule violated" if m["rule_violation"]
                                                                         else ", rules kept")
        for i, (ax, k) in enumerate(zip(row, r["steps"])):
            draw_crossing(ax, r["states"], k, r["planned"], r["estimated_goals"], goals, limits,
                          collided=r.get("collision_step") is not None and k >= r["collision_step"], labels=i == 0)
            ax.set_title(f"{METHOD_TITLES.get(r['method'], r['method'])}, t = {k * 0.1:.1f} s", fontsize=9)
        row[0].set_ylabel(f"seed {r['seed']}, K = {r['K']}: {outcome}\ny [m]", fontsize=9)
        row[0].legend(fontsize=6, loc="lower left")
        for ax in row[len(r["steps"]):]:
            ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("x [m]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def animate_crossing(path, states, planned, estimated_goals, goals, title="", frames=50, fps=8, dpi=80,
                     collision_step=None):
    """A GIF of one run (about ``frames`` frames, evenly spread over the run)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    n = len(states) - 1
    picks = np.unique(np.linspace(0, n, min(frames, n + 1)).round().astype(int))
    fig, ax = plt.subplots(figsize=(4.6, 4.6), constrained_layout=True)
    limits = _limits(goals, states)

    def draw(k):
        ax.clear()
        hit = collision_step is not None and k >= collision_step
        draw_crossing(ax, states, k, planned, estimated_goals, goals, limits, collided=hit, labels=False)
        ax.set_title(f"{title}  t = {k * 0.1:.1f} s" + ("  COLLISION" if hit else ""), fontsize=8)
        return []

    anim = FuncAnimation(fig, draw, frames=picks, blit=False)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)

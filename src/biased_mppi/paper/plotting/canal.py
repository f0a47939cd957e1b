"""Figures of the canal experiment: the map with one run's trajectories per method, and an animation.

Shapes (A vessels, N steps, T horizon): states [N + 1, A*6]; plans [N, A, T + 1, 2] (vessel a's own
planned positions, from its planner's joint plan); predicted [N, A, T + 1, 2] (the learned model's
prediction of vessel a) or None; goals [A, 2] the final goals; paths [A, P, 2] the global paths.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from biased_mppi.paper.plotting.vessels import METHOD_TITLES, VESSEL_COLOURS, hull_outline  # noqa: E402

__all__ = ["draw_map", "draw_run", "map_figure", "animate_canal"]


def draw_map(ax, canal):
    """Water (light blue) and land (grey) of a ``maps.CanalMap``."""
    x0, y0, x1, y1 = canal.bounds
    ax.add_patch(Polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], closed=True, facecolor="0.82", lw=0, zorder=0))
    ax.add_patch(Polygon(np.asarray(canal.water.exterior.coords), closed=True, facecolor="#d6e9f8",
                         edgecolor="0.4", lw=0.8, zorder=1))
    for hole in canal.water.interiors:
        ax.add_patch(Polygon(np.asarray(hole.coords), closed=True, facecolor="0.82", edgecolor="0.4", lw=0.8, zorder=1))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")


def draw_run(ax, states, goals, paths=None, k=None, plans=None, predicted=None, collided=False, hull_scale=2.0,
             every=None):
    """Trails up to step k (default: the whole run), hulls at k (drawn ``hull_scale`` times larger so
    that they show at map scale), goals, and at step k each planner's own plan (solid) and the learned
    prediction (dotted). ``every``: also draw hulls every that many steps along the trails."""
    a_count = goals.shape[0]
    s = states.reshape(len(states), a_count, 6)
    k = len(s) - 1 if k is None else k
    for a in range(a_count):
        colour = VESSEL_COLOURS[a % len(VESSEL_COLOURS)]
        if paths is not None:
            ax.plot(paths[a, :, 0], paths[a, :, 1], color=colour, lw=0.6, ls=":", alpha=0.8, zorder=2)
        ax.plot(s[: k + 1, a, 0], s[: k + 1, a, 1], color=colour, lw=1.4, zorder=3, label=f"vessel {a}")
        ax.plot(*s[0, a, :2], "s", color=colour, ms=4, zorder=4)
        ax.add_patch(Circle(goals[a], 1.0, facecolor="none", edgecolor=colour, lw=1.5, zorder=4))
        if every:
            for j in range(0, k, every):
                ax.add_patch(Polygon(hull_outline(s[j, a, :3], 0.9 * hull_scale, 0.45 * hull_scale), closed=True,
                                     facecolor=colour, alpha=0.35, lw=0, zorder=3))
        face = "tab:red" if collided else colour
        ax.add_patch(Polygon(hull_outline(s[k, a, :3], 0.9 * hull_scale, 0.45 * hull_scale), closed=True,
                             facecolor=face, edgecolor="k", lw=0.6, zorder=6))
        if plans is not None and k < len(plans):
            ax.plot(plans[k, a, :, 0], plans[k, a, :, 1], color=colour, lw=2.0, alpha=0.9, zorder=5)
        if predicted is not None and k < len(predicted):
            ax.plot(predicted[k, a, :, 0], predicted[k, a, :, 1], color="k", lw=1.0, ls=":", zorder=5)


def map_figure(path, canal, runs, title=""):
    """One panel per run: runs = list of dict(method, seed, K, states, goals, paths, metrics)."""
    fig, axes = plt.subplots(len(runs), 1, figsize=(11, 5.8 * len(runs)), squeeze=False, constrained_layout=True)
    for ax, r in zip(axes[:, 0], runs):
        draw_map(ax, canal)
        draw_run(ax, r["states"], r["goals"], r["paths"], every=100)
        m = r["metrics"]
        outcome = "success" if m["success"] else ("deadlock" if m["deadlock"] else "collision")
        extra = f", all arrived after {m['time_to_arrival']:.1f} s" if m["success"] else ""
        ax.set_title(f"{METHOD_TITLES.get(r['method'], r['method'])}, seed {r['seed']}, K = {r['K']}: {outcome}{extra}"
                     + (", rule violated" if m["rule_violation"] else ""), fontsize=10)
        ax.set_ylabel("y [m]")
        ax.legend(fontsize=7, loc="upper right", ncol=4)
    axes[-1, 0].set_xlabel("x [m]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def animate_canal(path, canal, states, goals, paths=None, plans=None, predicted=None, title="", frames=60, fps=8,
                  dpi=70, collision_step=None):
    """A GIF of one run over the whole map (about ``frames`` frames, evenly spread over the run)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    n = len(states) - 1
    picks = np.unique(np.linspace(0, n, min(frames, n + 1)).round().astype(int))
    fig, ax = plt.subplots(figsize=(9, 4.9), constrained_layout=True)

    def draw(k):
        ax.clear()
        hit = collision_step is not None and k >= collision_step
        draw_map(ax, canal)
        draw_run(ax, states, goals, paths, k=k, plans=plans, predicted=predicted, collided=hit)
        ax.set_title(f"{title}  t = {k * 0.1:.1f} s" + ("  COLLISION" if hit else ""), fontsize=8)
        return []

    anim = FuncAnimation(fig, draw, frames=picks, blit=False)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)

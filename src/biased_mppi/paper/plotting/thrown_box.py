"""The thrown-box figures: the paper's Fig. 8 (the best sampled trajectories at the moment the box
lands, coloured by cost) and an animation of one run.

Shapes: K samples, T horizon, N episode steps; positions are [.., 2] in metres, robot states [.., 3]
(px, py, theta).
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

__all__ = ["draw_scene", "sample_panel", "samples_shown", "fig8", "animate_run", "run_paths", "METHOD_TITLES"]

METHOD_TITLES = {"mppi": "MPPI", "biased": "Biased-MPPI (braking ancillary)"}
ROBOT_COLOUR = "tab:blue"
BOX_COLOUR = "tab:brown"


def draw_scene(ax, robot, box, goal, robot_radius, box_radius, cost_radius=None, trail=None, collided=False):
    """The robot (state [3]) with its heading, the box (position [2]) with the cost's radius dashed,
    the goal, and the path so far (trail [L, 2])."""
    artists = []
    if trail is not None and len(trail) > 1:
        artists += ax.plot(trail[:, 0], trail[:, 1], color=ROBOT_COLOUR, lw=1.0, alpha=0.6)
    artists.append(ax.add_patch(Circle(box, box_radius, facecolor=BOX_COLOUR, edgecolor="k", alpha=0.85, zorder=4)))
    if cost_radius is not None:
        artists.append(ax.add_patch(Circle(box, cost_radius, fill=False, ls="--", color=BOX_COLOUR, lw=1.0,
                                           zorder=4)))
    colour = "tab:red" if collided else ROBOT_COLOUR
    artists.append(ax.add_patch(Circle(robot[:2], robot_radius, facecolor=colour, edgecolor="k", zorder=5)))
    tip = robot[:2] + 1.6 * robot_radius * np.array([np.cos(robot[2]), np.sin(robot[2])])
    artists += ax.plot([robot[0], tip[0]], [robot[1], tip[1]], color="k", lw=1.5, zorder=6)
    artists += ax.plot(*goal, marker="*", color="tab:green", ms=14, zorder=6, ls="none")
    return artists


def sample_panel(ax, sampled_positions, costs, *, top=50, highlight=None, cmap="viridis", norm=None):
    """The ``top`` lowest-cost sampled paths (sampled_positions [K, T + 1, 2], costs [K]) coloured by
    cost (log scale, best drawn last); ``highlight``: (index, label) of a sample drawn dashed (the
    ancillary one). Returns the colour norm."""
    costs = np.asarray(costs, np.float64)
    finite = np.isfinite(costs)
    order = np.argsort(np.where(finite, costs, np.inf))[:top]
    if norm is None:
        lo, hi = costs[order].min(), costs[order].max()
        norm = LogNorm(max(lo, 1e-3), max(hi, lo * 1.01, 1e-3 * 1.01))
    worst_first = order[::-1]
    segments = [sampled_positions[k] for k in worst_first]
    colours = [plt.get_cmap(cmap)(norm(max(costs[k], norm.vmin))) for k in worst_first]
    ax.add_collection(LineCollection(segments, colors=colours, linewidths=1.0, alpha=0.9, zorder=3))
    if highlight is not None:
        index, label = highlight
        ax.plot(sampled_positions[index, :, 0], sampled_positions[index, :, 1], color="k", ls="--", lw=1.6,
                marker="o", ms=3, zorder=7, label=f"{label} sample (cost {costs[index]:.0f})")
    return norm


def samples_shown(top: int, num_samples: int) -> str:
    """Which samples ``sample_panel(..., top=top)`` draws out of K = num_samples, in words."""
    if num_samples <= top:
        return f"all {num_samples} samples"
    return f"the {top} lowest-cost of K = {num_samples} samples"


def _axes_limits(ax, goal, start):
    ax.set_xlim(min(start[0], -2.5) - 0.5, goal[0] + 1.3)
    ax.set_ylim(-2.0, 3.0)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)


def fig8(path, panels, goal, robot_radius, box_radius, cost_radius, top=50, title=""):
    """One panel per method, each with its own colour scale (the costs differ by orders of magnitude
    between methods; the colour bars give the values). panels: list of dict(method, time, robot [3],
    trail [L, 2], box [2], samples [K, T + 1, 2], costs [K], plan [T + 1, 2] (the new plan rolled
    out), braking (index or None), share (braking's weight share or None), collided (whole run)). Each
    panel's title says which samples it draws (``samples_shown``). Returns the figure."""
    fig, axes = plt.subplots(len(panels), 1, figsize=(8.5, 3.6 * len(panels)), constrained_layout=True,
                             squeeze=False)
    for ax, p in zip(axes[:, 0], panels):
        highlight = (p["braking"], "braking") if p.get("braking") is not None else None
        norm = sample_panel(ax, p["samples"], p["costs"], top=top, highlight=highlight)
        if p.get("plan") is not None:
            ax.plot(p["plan"][:, 0], p["plan"][:, 1], color="tab:orange", lw=2.0, zorder=6, label="new plan")
        draw_scene(ax, p["robot"], p["box"], goal, robot_radius, box_radius, cost_radius, trail=p["trail"])
        _axes_limits(ax, goal, p["trail"][0] if len(p["trail"]) else p["robot"])
        outcome = "collided later" if p["collided"] else "no collision in the run"
        extra = "" if p.get("share") is None else f", braking weight {100 * p['share']:.0f}%"
        ax.set_title(f"{METHOD_TITLES.get(p['method'], p['method'])}: t = {p['time']:.1f} s, the box has just landed"
                     f"{extra}\n{outcome}; showing {samples_shown(top, len(p['costs']))}", fontsize=10)
        sm = plt.cm.ScalarMappable(norm=norm, cmap="viridis")
        fig.colorbar(sm, ax=ax, label="sample cost S_k", shrink=0.9)
        ax.legend(loc="upper left", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return fig


def run_paths(path, panels, goal, robot_radius, box_radius, title=""):
    """Every run's path, one panel per method. panels: list of dict(method, runs), runs a list of
    dict(seed, path [L, 2] (the robot's ground truth), landing [2] (where its box came to rest),
    collided). A collided run is drawn red over the others, with its box. Returns the figure."""
    fig, axes = plt.subplots(len(panels), 1, figsize=(8.5, 3.4 * len(panels)), constrained_layout=True,
                             squeeze=False)
    for ax, p in zip(axes[:, 0], panels):
        runs = sorted(p["runs"], key=lambda r: r["collided"])  # collisions drawn last, on top
        for r in runs:
            colour = "tab:red" if r["collided"] else ROBOT_COLOUR
            ax.plot(r["path"][:, 0], r["path"][:, 1], color=colour, lw=1.2 if r["collided"] else 0.9,
                    alpha=0.9 if r["collided"] else 0.6, zorder=4 if r["collided"] else 3)
            ax.add_patch(Circle(r["landing"], box_radius, facecolor=BOX_COLOUR, edgecolor="none",
                                alpha=0.35 if r["collided"] else 0.08, zorder=2))
        start = runs[0]["path"][0] if runs else np.array([-5.0, 0.0])
        ax.add_patch(Circle(start, robot_radius, facecolor=ROBOT_COLOUR, edgecolor="k", zorder=5))
        ax.plot(*goal, marker="*", color="tab:green", ms=14, zorder=6, ls="none")
        _axes_limits(ax, goal, start)
        hits = sum(r["collided"] for r in runs)
        ax.set_title(f"{METHOD_TITLES.get(p['method'], p['method'])}: {hits}/{len(runs)} runs collided (red), "
                     "the boxes where they came to rest", fontsize=10)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return fig


def _frame_steps(n, frames, focus):
    """Up to about ``frames`` step indices in 0..n, dense inside focus = (a, b), sparse outside."""
    if focus is None:
        return np.unique(np.linspace(0, n, min(frames, n + 1)).round().astype(int))
    a, b = max(0, int(focus[0])), min(n, int(focus[1]))
    dense = np.arange(a, b + 1)
    if len(dense) > frames // 2:  # at most half of the frames on the focus
        dense = np.unique(np.linspace(a, b, max(2, frames // 2)).round().astype(int))
    rest = max(2, frames - len(dense))
    stride = max(1, int(np.ceil((n + 1 - len(dense)) / rest)))
    outside = np.concatenate([np.arange(0, a, stride), np.arange(b + stride, n + 1, stride), [n]])
    return np.unique(np.concatenate([dense, outside]).astype(int))


def animate_run(path, times, states, box_positions, box_velocities, planned_positions, goal, robot_radius,
                box_radius, cost_radius, horizon_dt, gaps, title="", focus=None, frames=60, fps=8, dpi=70):
    """A GIF of one run: states [N + 1, 3], box_positions / box_velocities [N + 1, 2] (true box, and
    the velocity the controller extrapolates), planned_positions [N, T + 1, 2] (each step's plan),
    gaps [N + 1] robot-box clearance [m]. About ``frames`` frames: every step inside ``focus``
    = (first, last) step (the throw), the rest of the run evenly spread over the remaining frames."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    n = len(states) - 1
    picks = _frame_steps(n, frames, focus)
    fig, ax = plt.subplots(figsize=(7.2, 3.6), constrained_layout=True)
    horizon = planned_positions.shape[1] - 1
    hit_so_far = np.minimum.accumulate(gaps) < 0.0

    def draw(k):
        ax.clear()
        _axes_limits(ax, goal, states[0])
        if k < n:
            ax.plot(planned_positions[k, :, 0], planned_positions[k, :, 1], color="tab:orange", lw=1.4,
                    label="plan")
            if np.any(box_velocities[k] != 0.0):
                pred = box_positions[k] + box_velocities[k] * horizon_dt * np.arange(horizon + 1)[:, None]
                ax.plot(pred[:, 0], pred[:, 1], color=BOX_COLOUR, ls=":", lw=1.4, label="predicted box")
        draw_scene(ax, states[k], box_positions[k], goal, robot_radius, box_radius, cost_radius,
                   trail=states[: k + 1, :2], collided=bool(gaps[k] < 0.0))
        status = "COLLISION" if hit_so_far[k] else f"clearance {gaps[: k + 1].min():.2f} m"
        ax.set_title(f"{title}  t = {times[k]:.1f} s  ({status})", fontsize=9)
        handles, _ = ax.get_legend_handles_labels()
        if handles:
            ax.legend(loc="upper right", fontsize=7)
        return []

    anim = FuncAnimation(fig, draw, frames=picks, blit=False)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)

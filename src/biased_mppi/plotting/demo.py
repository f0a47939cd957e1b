"""The demo figure: angle over time for both methods, and one step's sample fan.

Every panel draws the same quantity on the same axis: |angle from upright| in [0, pi] rad (0 upright,
pi hanging down; ``off_upright``), which has no jump where the wrapped angle passes +-pi; the fan's
predicted angles are folded the same way. The swing-up criterion (``demos.gym_pendulum.gym_metrics``)
is a box at the end of the run that a swung-up run stays inside; a run that did not swing up is drawn
grey and dashed, and the legend counts both kinds.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from biased_mppi.demos.gym_pendulum import UPRIGHT_TOLERANCE, UPRIGHT_WINDOW  # noqa: E402
from biased_mppi.plotting.fans import sample_fan  # noqa: E402

__all__ = ["demo_figure", "swing_up_criterion", "off_upright"]

COLOURS = {"classic": "tab:red", "biased": "tab:blue"}
FAILED = dict(color="dimgray", ls="--", lw=1.1, alpha=0.9, zorder=3)  # a run that did not swing up


def off_upright(angle):
    """|angle from upright| in [0, pi] of angles [...] (rad, wrapped or not; 0 = upright)."""
    return np.abs((np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi)


def _angle_axis(ax, label: str) -> None:
    ax.set_ylabel(f"{label} [rad]")
    ax.set_ylim(-0.05, np.pi + 0.15)
    ax.set_yticks([0.0, np.pi / 2, np.pi], ["0 (upright)", "pi/2", "pi (down)"])


def swing_up_criterion(dt, tolerance=UPRIGHT_TOLERANCE, window=UPRIGHT_WINDOW) -> str:
    """The swing-up criterion in words: |angle| below ``tolerance`` at each of the last ``window`` steps."""
    return f"swing-up: |angle from upright| < {tolerance:g} rad at every one of the last {window} steps " \
           f"({window * dt:g} s)"


def demo_figure(path, dt, angles: dict, swung_up: dict, fan: dict, title: str, *, tolerance=UPRIGHT_TOLERANCE,
                window=UPRIGHT_WINDOW):
    """angles: method -> [S, N + 1] angles from upright (wrapped or not); swung_up: method -> [S] bool;
    fan: dict(times [T + 1], angles [K, T + 1] and plan [T + 1] predicted angles (wrapped or not), costs [K],
    highlight, labels, step). tolerance [rad] and window [steps]: the swing-up criterion (drawn and stated).
    Returns the figure."""
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.8), constrained_layout=True)
    for ax, (method, ang) in zip(axes[:2], angles.items()):
        off = off_upright(ang)  # [S, N + 1]
        ok = np.asarray(swung_up[method], bool)
        n = off.shape[0]
        t = np.arange(off.shape[1]) * dt
        labels = {True: f"{int(ok.sum())}/{n} swung up", False: f"{n - int(ok.sum())}/{n} did not swing up"}
        for s in range(n):  # one line per run, in seed order; failures drawn on top
            style = dict(color=COLOURS.get(method, "k"), lw=1.2, alpha=0.7, zorder=2) if ok[s] else FAILED
            ax.plot(t, off[s], label=labels.pop(bool(ok[s]), "_nolegend_"), **style)
        start = t[max(0, len(t) - window)]
        ax.fill_between([start, t[-1]], 0.0, tolerance, color="green", alpha=0.3, lw=0,
                        label=f"swing-up box: < {tolerance:g} rad for the last {window * dt:g} s")
        ax.set_title(f"{method}: {int(ok.sum())}/{n} runs swing up")
        ax.set_xlabel("time [s]")
        _angle_axis(ax, "|angle from upright|")
        ax.legend(loc="upper right", fontsize=8)
    sample_fan(axes[2], fan["times"], off_upright(fan["angles"]), fan["costs"], highlight=fan["highlight"],
               highlight_labels=fan["labels"], plan=off_upright(fan["plan"]))
    axes[2].set_title(f"Biased-MPPI samples at step {fan['step']}, coloured by cost")
    axes[2].set_xlabel("time ahead [s]")
    _angle_axis(axes[2], "predicted |angle from upright|")
    axes[2].legend(loc="lower left", fontsize=8)
    fig.suptitle(f"{title}\n{swing_up_criterion(dt, tolerance, window)}")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return fig

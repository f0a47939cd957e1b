"""The demo figure: angle over time for both methods, and one step's sample fan.

The angle is drawn as |angle from upright| in [0, pi] (0 upright, pi hanging down): it has no jump
where the wrapped angle passes +-pi, and the swing-up criterion (``scenarios.gym_pendulum.gym_metrics``)
is a box at the end of the run that a swung-up run stays inside.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from biased_mppi.plotting.fans import sample_fan  # noqa: E402
from biased_mppi.scenarios.gym_pendulum import UPRIGHT_TOLERANCE, UPRIGHT_WINDOW  # noqa: E402

__all__ = ["demo_figure", "swing_up_criterion"]


def swing_up_criterion(dt, tolerance=UPRIGHT_TOLERANCE, window=UPRIGHT_WINDOW) -> str:
    """The swing-up criterion in words: |angle| below ``tolerance`` at each of the last ``window`` steps."""
    return f"swing-up: |angle from upright| < {tolerance:g} rad at every one of the last {window} steps " \
           f"({window * dt:g} s)"


def demo_figure(path, dt, angles: dict, swung_up: dict, fan: dict, title: str, *, tolerance=UPRIGHT_TOLERANCE,
                window=UPRIGHT_WINDOW):
    """angles: method -> [S, N + 1] angles from upright (wrapped or not); swung_up: method -> [S] bool;
    fan: dict(times [T + 1], angles [K, T + 1], costs [K], plan [T + 1], highlight, labels, step).
    tolerance [rad] and window [steps]: the swing-up criterion (drawn and stated). Returns the figure."""
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.8), constrained_layout=True)
    colours = {"classic": "tab:red", "biased": "tab:blue"}
    for ax, (method, ang) in zip(axes[:2], angles.items()):
        off_upright = np.abs((np.asarray(ang) + np.pi) % (2 * np.pi) - np.pi)  # [S, N + 1] in [0, pi]
        t = np.arange(off_upright.shape[1]) * dt
        labelled = set()
        for s in range(off_upright.shape[0]):
            ok = bool(swung_up[method][s])
            label = ("swung up" if ok else "did not swing up") if ok not in labelled else "_nolegend_"
            labelled.add(ok)
            ax.plot(t, off_upright[s], color=colours.get(method, "k"), alpha=0.8 if ok else 0.35,
                    lw=1.2 if ok else 0.8, label=label)
        start = t[max(0, len(t) - window)]
        ax.fill_between([start, t[-1]], 0.0, tolerance, color="green", alpha=0.3, lw=0,
                        label=f"swing-up box: < {tolerance:g} rad for the last {window * dt:g} s")
        ok = int(np.sum(swung_up[method]))
        ax.set_title(f"{method}: {ok}/{off_upright.shape[0]} runs swing up")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("|angle from upright| [rad]")
        ax.set_ylim(-0.05, np.pi + 0.15)
        ax.set_yticks([0.0, np.pi / 2, np.pi], ["0 (upright)", "pi/2", "pi (down)"])
        ax.legend(loc="upper right", fontsize=8)
    sample_fan(axes[2], fan["times"], fan["angles"], fan["costs"], highlight=fan["highlight"],
               highlight_labels=fan["labels"], plan=fan["plan"])
    axes[2].set_title(f"Biased-MPPI samples at step {fan['step']}, coloured by cost")
    axes[2].set_xlabel("time ahead [s]")
    axes[2].set_ylabel("predicted angle [rad]")
    axes[2].legend(loc="lower left", fontsize=8)
    fig.suptitle(f"{title}\n{swing_up_criterion(dt, tolerance, window)}")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return fig

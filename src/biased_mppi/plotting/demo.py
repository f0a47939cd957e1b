"""The demo figure: angle over time for both methods, and one step's sample fan."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from biased_mppi.plotting.fans import sample_fan  # noqa: E402

__all__ = ["demo_figure"]


def demo_figure(path, dt, angles: dict, swung_up: dict, fan: dict, title: str):
    """angles: method -> [S, N + 1] wrapped angles; swung_up: method -> [S] bool;
    fan: dict(times [T + 1], angles [K, T + 1], costs [K], plan [T + 1], highlight, labels, step)."""
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.8), constrained_layout=True)
    colours = {"classic": "tab:red", "biased": "tab:blue"}
    for ax, (method, ang) in zip(axes[:2], angles.items()):
        t = np.arange(ang.shape[1]) * dt
        for s in range(ang.shape[0]):
            ax.plot(t, ang[s], color=colours.get(method, "k"), alpha=0.8 if swung_up[method][s] else 0.35,
                    lw=1.2 if swung_up[method][s] else 0.8)
        ax.axhspan(-0.1, 0.1, color="green", alpha=0.15, label="upright (|angle| < 0.1 rad)")
        ok = int(np.sum(swung_up[method]))
        ax.set_title(f"{method}: {ok}/{ang.shape[0]} runs swing up")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("angle from upright [rad]")
        ax.set_ylim(-np.pi - 0.2, np.pi + 0.2)
        ax.legend(loc="upper right", fontsize=8)
    sample_fan(axes[2], fan["times"], fan["angles"], fan["costs"], highlight=fan["highlight"],
               highlight_labels=fan["labels"], plan=fan["plan"])
    axes[2].set_title(f"Biased-MPPI samples at step {fan['step']}, coloured by cost")
    axes[2].set_xlabel("time ahead [s]")
    axes[2].set_ylabel("predicted angle [rad]")
    axes[2].legend(loc="lower left", fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)

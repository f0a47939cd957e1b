"""The paper's Fig. 6 for the rotary pendulum: one Biased-MPPI episode, with the samples and the
planned input sequence at three instants and the most influential ancillary controller highlighted."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["influence_figure", "upright_unwrapped"]

ANCILLARY_COLOURS = {"ebc": "tab:orange", "lqr": "tab:purple", "lqi": "tab:green"}


def upright_unwrapped(alpha):
    """alpha [N] (rad, wrapped or not; 0 = upright) as one continuous curve, no +-pi jumps, shifted by the
    multiple of 2 pi that puts its last value in [-pi, pi] (a run that ends upright ends at 0)."""
    alpha = np.unwrap(np.asarray(alpha, np.float64))
    return alpha - 2 * np.pi * np.round(alpha[-1] / (2 * np.pi))


def _pi_ticks(ax, values) -> None:
    """Ticks at the multiples of pi / 2 the values span."""
    lo, hi = np.floor(np.min(values) / (np.pi / 2)), np.ceil(np.max(values) / (np.pi / 2))
    halves = np.arange(lo, hi + 1).astype(int)
    names = {0: "0", 1: "pi/2", -1: "-pi/2", 2: "pi", -2: "-pi"}
    ax.set_yticks(halves * np.pi / 2, [names.get(h, f"{h // 2}pi" if h % 2 == 0 else f"{h}pi/2") for h in halves])


def influence_figure(path, dt, states, controls, snapshots, names, title=""):
    """states [N + 1, 4], controls [N, 1]; snapshots: list of dict(step, samples [K, T], plan [T],
    shares [J], ancillary [J, T]) for the chosen instants; names: the J ancillary names. The legend
    entries are drawn artists themselves (the first of each kind), so they show the styles used. The
    pendulum angle (``states[:, 1]``) is drawn unwrapped (``upright_unwrapped``). Returns the figure."""
    fig, axes = plt.subplots(3, 1, figsize=(12, 9), sharex=True, constrained_layout=True,
                             gridspec_kw=dict(height_ratios=[2.2, 1, 1]))
    t = np.arange(len(controls)) * dt
    ax = axes[0]
    ax.step(t, controls[:, 0], where="post", color="k", lw=1.4, label="applied input")
    labelled = set()

    def once(label):
        """``label`` for the first artist of its kind, none for the others."""
        if label in labelled:
            return "_nolegend_"
        labelled.add(label)
        return label

    for snap in snapshots:
        k = snap["step"]
        tt = (k + np.arange(snap["plan"].shape[0])) * dt
        for sample in snap["samples"]:
            ax.plot(tt, sample, color="0.6", lw=0.4, alpha=0.35, label=once("samples"))
        top = int(np.argmax(snap["shares"]))
        name = names[top]
        for j, other in enumerate(names):
            if j != top:
                ax.plot(tt, snap["ancillary"][j], color=ANCILLARY_COLOURS.get(other, f"C{j}"), lw=1.0, ls=":",
                        label=once(f"{other.upper()} input sequence"))
        if snap["shares"][top] >= 0.01:
            ax.plot(tt, snap["ancillary"][top], color=ANCILLARY_COLOURS.get(name, "C3"), lw=2.6, ls="--",
                    label=f"t = {k * dt:.2f} s: most influential {name.upper()} "
                          f"({100 * snap['shares'][top]:.0f}% of weight)")
        else:
            ax.plot(tt, snap["ancillary"][top], color=ANCILLARY_COLOURS.get(name, "C3"), lw=1.0, ls=":",
                    label=f"t = {k * dt:.2f} s: no ancillary controller carries weight")
        ax.plot(tt, snap["plan"], color="tab:blue", lw=2.2, label=once("planned input sequence"))
        ax.axvline(k * dt, color="0.3", lw=0.8, ls="--", label=once("instants shown"))
    ax.set_ylabel("voltage [V]")
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda i: labels[i].startswith("t = "))  # the instants last
    ax.legend([handles[i] for i in order], [labels[i] for i in order], fontsize=8, loc="upper right")
    ax.set_title(title)
    ts = np.arange(len(states)) * dt
    axes[1].plot(ts, states[:, 0], label="theta (arm)")
    axes[1].axhline(1.0, color="k", lw=0.8, ls=":", label="theta_r")
    axes[1].set_ylabel("[rad]")
    axes[1].legend(fontsize=8)
    alpha = upright_unwrapped(states[:, 1])
    axes[2].plot(ts, alpha, color="tab:red", label="alpha (pendulum, 0 = upright; unwrapped, ends in [-pi, pi])")
    axes[2].set_ylabel("[rad]")
    _pi_ticks(axes[2], alpha)
    axes[2].set_xlabel("time [s]")
    axes[2].legend(fontsize=8)
    last = max(s["step"] for s in snapshots) + snapshots[0]["plan"].shape[0]
    axes[0].set_xlim(0, min(len(controls), max(last, 100)) * dt)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return fig

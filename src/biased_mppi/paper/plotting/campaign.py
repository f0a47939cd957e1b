"""Campaign figures: box plots of a metric per method and K (the paper's pendulum box-plot figure)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["box_plots", "METHOD_COLOURS"]

METHOD_COLOURS = {"biased": "tab:blue", "mppi": "tab:red", "ia-mppi": "tab:red", "switching": "tab:green"}


def box_plots(path, rows, metrics, labels=None, methods=None, log=(), names=None):
    """One panel per metric; per K a group of boxes, one per method. A method without K (e.g. the
    switching controller) is repeated in every group, hatched. labels: {metric: axis label}; names:
    {method: legend entry} (default: the method)."""
    methods = methods or sorted({r["method"] for r in rows})
    ks = sorted({r["K"] for r in rows if r["K"] is not None})
    fig, axes = plt.subplots(1, len(metrics), figsize=(6.5 * len(metrics), 4.5), constrained_layout=True,
                             squeeze=False)
    width = 0.8 / max(1, len(methods))
    for ax, metric in zip(axes[0], metrics):
        for i, method in enumerate(methods):
            data, pos = [], []
            for j, k in enumerate(ks or [None]):
                vals = [r[metric] for r in rows if r["method"] == method and r["K"] in (k, None)]
                vals = [v for v in vals if v is not None and np.isfinite(v)]
                if vals:
                    data.append(vals)
                    pos.append(j + (i - (len(methods) - 1) / 2) * width)
            if not data:
                continue
            colour = METHOD_COLOURS.get(method, f"C{i}")
            bp = ax.boxplot(data, positions=pos, widths=width * 0.85, patch_artist=True, showfliers=True,
                            flierprops=dict(markersize=3, markerfacecolor=colour, markeredgecolor=colour))
            for patch in bp["boxes"]:
                patch.set_facecolor(colour)
                patch.set_alpha(0.55)
                if not any(r["K"] is not None for r in rows if r["method"] == method):
                    patch.set_hatch("//")
            for med in bp["medians"]:
                med.set_color("k")
            ax.plot([], [], color=colour, lw=8, alpha=0.55, label=(names or {}).get(method, method))
        ax.set_xticks(range(len(ks)) if ks else [0])
        ax.set_xticklabels([str(k) for k in ks] if ks else ["-"])
        ax.set_xlabel("samples K")
        ax.set_ylabel((labels or {}).get(metric, metric))
        if metric in log:
            ax.set_yscale("log")
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)

"""Sample fans: every sampled trajectory of one control step, coloured by its cost."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize

__all__ = ["sample_fan"]


def sample_fan(ax, times, values, costs, *, highlight=(), highlight_labels=(), plan=None, cmap="viridis",
               label="cost"):
    """Draw samples [K, L] over times [L], coloured by costs [K] (low cost = dark, drawn on top).

    highlight: sample indices drawn thick and labelled (e.g. the ancillary samples); plan: [L] drawn
    as a black line. Infinite costs are drawn grey.
    """
    values = np.asarray(values)
    costs = np.asarray(costs, np.float64)
    finite = np.isfinite(costs)
    lo, hi = (np.min(costs[finite]), np.max(costs[finite])) if finite.any() else (0.0, 1.0)
    norm = Normalize(lo, hi if hi > lo else lo + 1.0)
    order = np.argsort(-np.where(finite, costs, np.inf))  # worst first, best drawn last
    segments = [np.column_stack([times, values[k]]) for k in order]
    colours = [plt.get_cmap(cmap)(norm(costs[k])) if finite[k] else (0.6, 0.6, 0.6, 0.4) for k in order]
    ax.add_collection(LineCollection(segments, colors=colours, linewidths=0.8, alpha=0.8))
    for idx, name in zip(highlight, highlight_labels):
        ax.plot(times, values[idx], lw=2.2, ls="--", label=f"{name} (cost {costs[idx]:.0f})")
    if plan is not None:
        ax.plot(times, plan, color="k", lw=2.0, label="new plan")
    ax.autoscale_view()
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    ax.figure.colorbar(sm, ax=ax, label=label)
    return ax

"""Filters on the new plan: smoothing applied after the weighted average, before the plan is used.

A plan filter is any object with the methods of ``PlanFilter``: ``validate(horizon)`` and
``apply(plan [T, m]) -> [T, m]`` (pure, traceable). The controller clips the filtered plan to the
input bounds again, applies its first input and shifts it for the next step; ``StepInfo.plan`` is
the filtered plan.

``SavitzkyGolay(window, order)``: the least-squares polynomial smoother of Savitzky and Golay along the
horizon, per input, exactly as ``scipy.signal.savgol_filter(plan, window, order, axis=0,
mode="interp")`` (defaults: window 9, order 2). Linear in the plan, so it is one fixed [T, T]
matrix, computed once per horizon from scipy's filter and applied as a matmul.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Protocol, runtime_checkable

import jax.numpy as jnp
import numpy as np

__all__ = ["PlanFilter", "SavitzkyGolay"]


@runtime_checkable
class PlanFilter(Protocol):
    """What the controller needs from a plan filter.

    ``validate(horizon)``: raise ``ValueError`` with a fix if the filter cannot serve plans of this
    horizon (called when the config is built).
    ``apply(plan) -> plan``: the filtered plan [T, m] of the new plan [T, m]; pure and traceable (called
    inside the jitted step, before the plan is clipped to the bounds again).
    """

    def validate(self, horizon: int) -> None: ...

    def apply(self, plan): ...


@functools.lru_cache(maxsize=32)
def _savgol_matrix(horizon: int, window: int, order: int) -> np.ndarray:
    from scipy.signal import savgol_filter

    return savgol_filter(np.eye(horizon), window, order, axis=0, mode="interp")  # column j: response to e_j


def _is_int(value) -> bool:
    """A Python or NumPy integer (not a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


@dataclasses.dataclass(frozen=True)
class SavitzkyGolay:
    """Savitzky-Golay smoothing of the plan along the horizon (``window`` odd, ``order < window``)."""

    window: int = 9
    order: int = 2

    def validate(self, horizon: int) -> None:
        w, p = self.window, self.order
        if not (_is_int(w) and w >= 3 and w % 2 == 1):
            raise ValueError(f"SavitzkyGolay.window must be an odd integer >= 3, got {w!r}")
        if not (_is_int(p) and 0 <= p < w):
            raise ValueError(f"SavitzkyGolay.order must be an integer in [0, window - 1] = [0, {w - 1}], got {p!r}")
        if w > horizon:
            raise ValueError(f"SavitzkyGolay.window ({w}) is longer than the horizon T = {horizon}; use window <= T")

    def matrix(self, horizon: int) -> np.ndarray:
        """F [T, T] with filtered = F @ plan."""
        return _savgol_matrix(horizon, self.window, self.order)

    def apply(self, plan):
        return jnp.asarray(self.matrix(plan.shape[0]), plan.dtype) @ plan

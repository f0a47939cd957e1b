"""Named sampling settings for the experiments: a sampler and an optional plan filter, shared by every
method of an experiment (a baseline is never given other noise than the method it is compared with).

A scenario stores the preset's *name* (so it travels through campaign options and results files),
builds the preset once and gives those very objects to every method's controllers; its ``describe()``
records their repr (read from the controller's config), so that results made with different sampling
never mix in one folder.

  white      white noise, no filter (what the peers use; our default before smooth sampling)
  knots      N(0, Sigma_s) at a knot every 5 steps, linear interpolation, unit per-step variance
  knots10    the same with a knot every 10 steps (1 s for the vessels): the vessel experiments' choice
  halton     the authors' Halton-spline noise (mppi_torch "halton"), one set reused every step
  halton-sg  the same plus their Savitzky-Golay filter (window 9, order 2) on each new plan
"""

from __future__ import annotations

from biased_mppi.core.filters import SavitzkyGolay
from biased_mppi.core.samplers import halton_spline, knots, white

__all__ = ["SAMPLING_PRESETS", "sampling_preset"]

SAMPLING_PRESETS = ("white", "knots", "knots10", "halton", "halton-sg")


def sampling_preset(name: str):
    """(sampler, plan_filter or None) of a preset (``SAMPLING_PRESETS``)."""
    if name == "white":
        return white(), None
    if name == "knots":
        return knots(5), None
    if name == "knots10":
        return knots(10), None
    if name == "halton":
        return halton_spline(reuse=True), None
    if name == "halton-sg":
        return halton_spline(reuse=True), SavitzkyGolay(9, 2)
    raise ValueError(f"unknown sampling preset {name!r}; choose from {list(SAMPLING_PRESETS)}")


"""Named sampling settings for the experiments: a sampler and an optional plan filter, shared by every
method of an experiment (a baseline is never given other noise than the method it is compared with).

The presets, their descriptions and their builders are one table, ``biased_mppi.sampling_presets.PRESETS``
(standard library only, so that help texts read it without loading JAX); ``SAMPLING_PRESETS`` lists its
names in order and ``sampling_preset(name)`` builds one.

A scenario stores the preset's *name* (so it travels through campaign options and results files),
builds the preset once and gives those very objects to every method's controllers; its ``describe()``
records their repr (read from the controller's config), so that results made with different sampling
never mix in one folder.
"""

from __future__ import annotations

import biased_mppi.core as core
from biased_mppi.sampling_presets import PRESETS

__all__ = ["PRESETS", "SAMPLING_PRESETS", "sampling_preset"]

SAMPLING_PRESETS = tuple(PRESETS)


def sampling_preset(name: str):
    """(sampler, plan_filter or None) of a preset (``SAMPLING_PRESETS``; ValueError for another name)."""
    if name not in PRESETS:
        raise ValueError(f"unknown sampling preset {name!r}; choose from {list(SAMPLING_PRESETS)}")
    return PRESETS[name].build(core)

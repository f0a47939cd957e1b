"""The paper's experiments: one ``Experiment`` entry each, which drives the campaign commands, ``reproduce``
and ``report``.

An entry binds an experiment's name (the results header's ``experiment``, the folder's and the
command's name), the paper's section and numbers, its scenario factory, the methods reproduced, the
command's own options (``Option``: flags mapped to scenario options), the grid of each preset
(``tiny`` for the tests, ``quick``, ``full`` = the paper's size), its report module (under
``paper.reports``: ``render(out, rows, scenario, replay, frames) -> {name: path}`` and ``compare(rows)``,
our numbers beside the paper's, which the module also holds) and the figures in report order. Adding an
experiment is a scenario module,
its report module and one ``register(Experiment(...))`` in a module of this package (one per
experiment; ``base`` holds what they share), imported below in the order the commands and
``reproduce`` list them.
"""

from biased_mppi.paper.registry.base import (EXPERIMENTS, PRESETS, VESSEL_OPTIONS, Experiment, Option, Preset,
                                           register, unregister)
# One module per experiment; importing them registers them, in this order.
from biased_mppi.paper.registry import pendulum, crossing, canal, thrown_box  # noqa: E402, F401, I001
from biased_mppi.paper.registry.thrown_box import THROWN_BOX_SAMPLING  # noqa: E402

__all__ = ["Option", "Preset", "Experiment", "EXPERIMENTS", "PRESETS", "VESSEL_OPTIONS", "THROWN_BOX_SAMPLING",
           "register", "unregister"]

"""What every experiment scenario shares (the contract is ``experiments.contract.Scenario``): the check
of a (method, K) before anything is built, and the planner settings ``describe()`` records, read from
the controller that runs.

A sampling method with J ancillary controllers needs an integer K >= J + 1: one sample per ancillary
controller plus the previous plan (``core.Controller`` and ``core.TwoStageController`` refuse fewer).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["check_method", "check_samples", "noise_cov_of", "eta_band", "weighting_name", "ancillary_names"]


def check_method(scenario: str, method: str, methods: Sequence[str]) -> None:
    """ValueError unless ``method`` is one of ``methods``."""
    if method not in methods:
        raise ValueError(f"{scenario}: unknown method {method!r}; choose from {list(methods)}")


def check_samples(scenario: str, method: str, num_samples, num_ancillary: int) -> None:
    """ValueError unless K = ``num_samples`` is an integer >= J + 1 (J = ``num_ancillary``)."""
    need = int(num_ancillary) + 1
    plural = "s" if num_ancillary != 1 else ""
    detail = f" ({num_ancillary} ancillary sample{plural} + 1 for the plan)" if num_ancillary else ""
    if isinstance(num_samples, bool) or not isinstance(num_samples, (int, np.integer)):
        # a ValueError, not a TypeError: the contract raises one kind for every (method, K) that cannot run
        raise ValueError(f"{scenario}: {method} samples, so it needs an integer K >= {need}{detail}; "  # noqa: TRY004
                         f"got K = {num_samples!r}")
    if num_samples < need:
        raise ValueError(f"{scenario}: {method} needs K >= {need}{detail}; got K = {int(num_samples)}")


def noise_cov_of(config, block: int | None = None):
    """Sigma_s of an ``MPPIConfig`` as a JSON value: the number given for a scalar; else the diagonal
    (the whole matrix if it is not diagonal); with ``block`` (inputs per agent), one agent's diagonal
    when every agent has the same one."""
    if np.ndim(config.noise_cov) == 0:
        return config.noise_cov
    cov = np.asarray(config.sampling_cov, np.float64)
    diag = np.diag(cov)
    if np.any(cov != np.diag(diag)):
        return cov.tolist()
    if block and len(diag) % block == 0 and np.array_equal(diag, np.tile(diag[:block], len(diag) // block)):
        return diag[:block].tolist()
    return diag.tolist()


def eta_band(config) -> list[float] | None:
    """[eta_min, eta_max] of the config's temperature rule (None for a rule without a band)."""
    rule = config.temperature_rule
    if not hasattr(rule, "eta_min"):
        return None
    return [rule.eta_min, rule.eta_max]


def weighting_name(config) -> str:
    """The weighting's name ("biased", "classic", or a weighting object's ``name``)."""
    return getattr(config.weighting, "name", config.weighting)


def ancillary_names(controller) -> list[str]:
    """The names of the controller's ancillary samples, in sample order (its first J source names)."""
    return list(controller.source_names[: controller.num_ancillary])

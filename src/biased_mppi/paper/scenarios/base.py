"""What every experiment scenario shares (the contract is ``experiments.contract.Scenario``): the check
of a (method, K) before anything is built, the planner settings ``describe()`` records, read from
the controller that runs (``planner_settings``), and the options of a single-agent scenario
(``SingleAgentOptions``; the vessel scenarios' are ``vessel_base.VesselScenario``).

A sampling method with J ancillary controllers needs an integer K >= J + 1: one sample per ancillary
controller plus the previous plan (``core.Controller`` and ``core.TwoStageController`` refuse fewer).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from biased_mppi.core import EtaBand, MPPIConfig

__all__ = ["check_method", "check_samples", "noise_cov_of", "eta_band", "weighting_name", "ancillary_names",
           "planner_settings", "SingleAgentOptions"]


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


def planner_settings(controller, block: int | None = None, **settings) -> dict:
    """The planner part of a scenario's ``describe()``, read from the controller that runs: horizon, K,
    noise_cov (``noise_cov_of(config, block)``), temperature0, eta (``eta_band``) and weighting, then
    ``settings`` (a scenario's own planner entries, e.g. its sampling stages), then ancillary
    (``ancillary_names``). A scenario merges it into its record where its keys stand."""
    cfg = controller.config
    return {"horizon": cfg.horizon, "K": cfg.num_samples, "noise_cov": noise_cov_of(cfg, block),
            "temperature0": cfg.temperature, "eta": eta_band(cfg), "weighting": weighting_name(cfg),
            **settings, "ancillary": ancillary_names(controller)}


@dataclasses.dataclass(frozen=True)
class SingleAgentOptions:
    """The options (campaign options by field name) a single-agent scenario (the pendulum, the thrown box)
    shares: the episode length, which each sets, and its MPPI planner's T, Sigma_s, eta band and
    lambda_0. Defaults: T = 50, Sigma_s = 0.5, eta in [5, 10], lambda_0 = 0.1; a scenario overrides
    what differs (the pendulum's band is [2, 5])."""

    num_steps: int
    horizon: int = 50
    noise_cov: float = 0.5
    eta_min: float = 5.0
    eta_max: float = 10.0
    temperature: float = 0.1

    def mppi_config(self, num_samples: int, **settings) -> MPPIConfig:
        """The planner's config with K = ``num_samples``, these options (the eta band as ``EtaBand``) and
        ``settings`` (the scenario's dimensions and bounds, its sampler, overrides)."""
        return MPPIConfig(horizon=self.horizon, num_samples=num_samples, noise_cov=self.noise_cov,
                          temperature=self.temperature, temperature_rule=EtaBand(self.eta_min, self.eta_max),
                          **settings)

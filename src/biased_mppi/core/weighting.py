"""Sample weights: the one place where costs become a new plan.

Shapes: costs [K]; controls, perturbations [T, m, K] (samples last, the rollout's layout);
plan [T, m].

A weighting (``Weighting``) decides what the weights are computed from: S_k plus an optional
per-sample control-cost term. ``bind(config)`` is called once, when the ``MPPIConfig`` is built: it
validates the weighting against the config and returns that term with everything constant
(precisions, factors) already computed, as ``control_cost(plan [T, m], samples [T, m, N],
temperature []) -> [N]`` (pure, traceable, each output depending on its own sample only), or None
for no term. Built-ins: ``BiasedWeighting`` (name "biased", no term) and ``ClassicWeighting``
(name "classic"); ``MPPIConfig(weighting="biased" | "classic")`` maps the names to them.

Biased-MPPI (paper Sec. III-A):  w_k = exp(-(S_k - min S) / lambda) / eta,
  eta = sum_k exp(-(S_k - min S) / lambda). No importance-sampling term, whatever the proposal mix.

Classic information-theoretic MPPI (paper eq. "original_weight", Williams et al. 2018): S is
augmented by the control cost
  (lambda / 2) sum_t [ u_t' Sigma^-1 u_t + 2 u_t' Sigma^-1 eps_t + eps_t' (Sigma^-1 - Sigma_s^-1) eps_t ]
with u the plan the samples were drawn around and eps_t = v_t - u_t the perturbation *after*
clipping. This is -lambda log(p(V) / q_s(V | U)) up to a constant, with p = N(0, Sigma) the base
measure and q_s = N(U, Sigma_s) the sampling density; for Sigma_s = Sigma the last term vanishes and
it is exactly the paper's expression.

Correlated samplers (``core.samplers``): when the noise has temporal covariance C_i per input
(eps_t = L z_t, Sigma_s = L L', Cov(z_i) = C_i over the horizon), q_s is N(U, Cov) with that joint
covariance, and the same -lambda log(p / q_s) becomes
  (lambda / 2) [ sum_t (u_t' Sigma^-1 u_t + 2 u_t' Sigma^-1 eps_t + eps_t' Sigma^-1 eps_t)
                 - sum_i zeta_i' C_i^-1 zeta_i ],      zeta_t = L^-1 eps_t,
which is the formula above when every C_i = I. Samplers without a density on R^T (knots, Halton)
are refused by the config for this weighting.

How other implementations differ from these formulas: ``docs/core.md``.

Degenerate costs: NaN counts as +inf. If some cost is -inf, the -inf samples share the weight
equally. If every cost is +inf there are no valid weights: ``ok`` is False, the weights are all zero
and eta is zero; the controller then falls back to its previous plan.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable
from typing import Any, ClassVar, Protocol, runtime_checkable

import jax.numpy as jnp
import numpy as np

__all__ = ["Weighting", "ControlCost", "BiasedWeighting", "ClassicWeighting", "ClassicControlCost",
           "WEIGHTINGS", "sanitize_costs", "normalized_weights", "classic_control_cost",
           "classic_control_cost_of_samples"]

ControlCost = Callable[[Any, Any, Any], Any]
"""``control_cost(plan [T, m], samples [T, m, N], temperature []) -> [N]``: the term added to S_k."""


@runtime_checkable
class Weighting(Protocol):
    """What the controller needs from a weighting.

    ``name``: a short identifier (recorded with results; the built-ins' are "biased" and "classic").
    ``bind(config) -> ControlCost | None``: called once by ``MPPIConfig`` after its own checks (the
    config's derived arrays, ``sampling_cov``, ``natural_cov_matrix``, ``bounds``, and its sampler are
    usable). Raise ``ValueError`` with a fix if the weighting cannot serve this config. Return the
    control-cost term with its constants computed here, not in the term, or None when the weights
    use S_k alone. Both controllers call the term in their shared weigh stage (``core.stages``) on
    the K sequences as applied (a ``TwoStageController`` on its joint samples; a ``Controller`` on
    its rolled-out samples and again on the feedback policies' actual inputs, so the term must treat
    samples independently); samples with an infinite cost get term 0.
    """

    name: str

    def bind(self, config) -> ControlCost | None: ...


class _Named:
    """A built-in weighting equals its name (``BiasedWeighting() == "biased"``), so code that compares
    ``MPPIConfig.weighting`` with a string keeps working."""

    name: ClassVar[str]

    def __eq__(self, other):
        if isinstance(other, str):
            return other == self.name
        return type(other) is type(self) or NotImplemented

    def __hash__(self):
        return hash(self.name)


@dataclasses.dataclass(frozen=True, eq=False)
class BiasedWeighting(_Named):
    """The paper's weighting: w_k ~ exp(-S_k / lambda), no importance term, valid for any mix of
    proposals and any sampler."""

    name: ClassVar[str] = "biased"

    def bind(self, config) -> None:
        """No control-cost term (None); refuses a natural covariance, which only the classic one uses."""
        if config.natural_cov is not None:
            raise ValueError("natural_cov only matters for weighting='classic'; remove it or switch weighting")


@dataclasses.dataclass(frozen=True, eq=False)
class ClassicControlCost:
    """The classic control-cost term of one config, its constants computed once (``ClassicWeighting.bind``).

    natural_precision: Sigma^-1 [m, m]. sampling_precision: Sigma_s^-1 [m, m], or None when Sigma_s =
    Sigma or the noise is correlated. temporal_precision: C_i^-1 [m, T, T] and sampling_chol_inverse:
    L^-1 [m, m] for correlated noise, else None. NumPy arrays in the config's dtype.
    """

    natural_precision: np.ndarray
    sampling_precision: np.ndarray | None
    temporal_precision: np.ndarray | None
    sampling_chol_inverse: np.ndarray | None

    def __call__(self, plan, samples, temperature):
        """The control cost [N] of the clipped samples [T, m, N] drawn around plan [T, m]."""
        return classic_control_cost_of_samples(plan, samples, temperature, self.natural_precision,
                                               self.sampling_precision, self.temporal_precision,
                                               self.sampling_chol_inverse)


@dataclasses.dataclass(frozen=True, eq=False)
class ClassicWeighting(_Named):
    """Information-theoretic MPPI: S_k plus -lambda log(p(V_k) / q_s(V_k | U)) (module docstring), with
    Sigma = ``MPPIConfig.natural_cov`` (default Sigma_s). Needs a sampler with a density on R^T."""

    name: ClassVar[str] = "classic"

    def bind(self, config) -> ClassicControlCost:
        horizon, m = int(config.horizon), int(config.control_dim)
        sampler = config.sampler
        temporal = sampler.temporal_precision(horizon, m)
        if temporal is None:
            raise ValueError(
                f"weighting='classic' needs the density the samples are drawn from, and {type(sampler).__name__} "
                "has no usable one on R^T (knot noise lives in a subspace, Halton points are deterministic, "
                "coloured noise with a large beta has a numerically singular covariance). Use "
                "weighting='biased' (no importance term, valid for any sampler) or a white/coloured sampler"
            )
        temporal = np.asarray(temporal, dtype=np.float64)
        if np.allclose(temporal, np.eye(horizon)[None]):
            temporal = None  # white: the per-step formula, no [T, T] quadratic form
        rule = config.temperature_rule
        if getattr(rule, "steers_eta", False):
            warnings.warn(
                f"weighting='classic' with {type(rule).__name__}, a rule that steers eta: the classic control-cost "
                "term scales with lambda, so holding eta at a target drives lambda to its upper clip and the task cost "
                "stops mattering (docs/core.md). Use FixedTemperature() with the classic weighting.",
                UserWarning,
                stacklevel=4,  # bind <- MPPIConfig.__post_init__ <- __init__ <- the caller
            )
        dtype = np.dtype(config.dtype)
        natural, sampling = config.natural_cov_matrix, config.sampling_cov
        natural_precision = np.asarray(np.linalg.inv(natural), dtype)
        if temporal is None:
            sampling_precision = None if np.allclose(natural, sampling) else np.asarray(np.linalg.inv(sampling), dtype)
            chol_inverse = None
        else:
            sampling_precision = None
            temporal = np.asarray(temporal, dtype)
            chol_inverse = np.asarray(np.linalg.inv(np.linalg.cholesky(sampling)), dtype)
        return ClassicControlCost(natural_precision, sampling_precision, temporal, chol_inverse)


WEIGHTINGS = {"biased": BiasedWeighting(), "classic": ClassicWeighting()}
"""The built-in weightings by name (what ``MPPIConfig(weighting="...")`` accepts)."""


def sanitize_costs(costs):
    """costs [K] with NaN replaced by +inf."""
    return jnp.where(jnp.isnan(costs), jnp.inf, costs)


def normalized_weights(costs, temperature):
    """(weights [K], eta [], ok []) for costs [K] and a temperature lambda > 0.

    Softmax of -costs / lambda computed after subtracting the minimum, so the best sample has
    unnormalised weight 1 and eta is in [1, K] whenever ok. Two reductions (min, sum): at small K
    every extra kernel is a visible share of the step.
    """
    costs = sanitize_costs(costs)
    low = jnp.min(costs)
    ok = low < jnp.inf
    # -inf minimum: the -inf samples share the weight; +inf minimum: nothing is valid.
    shifted = jnp.where(low == -jnp.inf, jnp.where(costs == -jnp.inf, 0.0, jnp.inf), costs - jnp.where(ok, low, 0.0))
    unnormalised = jnp.where(ok, jnp.exp(-shifted / temperature), 0.0)
    eta = jnp.sum(unnormalised)
    weights = unnormalised / jnp.where(ok, eta, 1.0)
    return weights, eta, ok


def classic_control_cost(plan, perturbations, temperature, natural_precision, sampling_precision,
                         temporal_precision=None, sampling_chol_inverse=None):
    """The information-theoretic control cost [K] (see the module docstring).

    plan [T, m]; perturbations [T, m, K] (clipped sample minus plan); precisions [m, m] are
    Sigma^-1 and Sigma_s^-1; pass ``sampling_precision=None`` when Sigma_s = Sigma (the
    eps' (Sigma^-1 - Sigma_s^-1) eps term is then zero and skipped).
    Correlated noise: ``temporal_precision`` [m, T, T] (C_i^-1) and ``sampling_chol_inverse`` [m, m]
    (L^-1); ``sampling_precision`` is then ignored.
    """
    pu = plan @ natural_precision.T  # [T, m]: Sigma^-1 u_t
    quad_u = jnp.sum(plan * pu)  # sum_t u' Sigma^-1 u (the same for every sample)
    cross = jnp.einsum("tm,tmk->k", pu, perturbations)
    return _classic_rest(quad_u, cross, perturbations, temperature, natural_precision, sampling_precision,
                         temporal_precision, sampling_chol_inverse)


def classic_control_cost_of_samples(plan, samples, temperature, natural_precision, sampling_precision,
                                    temporal_precision=None, sampling_chol_inverse=None):
    """``classic_control_cost`` from the clipped samples V [T, m, K] themselves (eps = V - U): the cross
    term is sum_t u_t' Sigma^-1 v_t - u' Sigma^-1 u, one pass over V with no [T, m, K] difference
    formed (the quadratic terms, when present, still form it)."""
    pu = plan @ natural_precision.T
    quad_u = jnp.sum(plan * pu)
    cross = jnp.einsum("tm,tmk->k", pu, samples) - quad_u
    needs_eps = temporal_precision is not None or sampling_precision is not None
    eps = samples - plan[:, :, None] if needs_eps else None
    return _classic_rest(quad_u, cross, eps, temperature, natural_precision, sampling_precision,
                         temporal_precision, sampling_chol_inverse)


def _classic_rest(quad_u, cross, perturbations, temperature, natural_precision, sampling_precision,
                  temporal_precision, sampling_chol_inverse):
    total = quad_u + 2.0 * cross
    if temporal_precision is not None:
        zeta = jnp.einsum("ij,tjk->tik", sampling_chol_inverse, perturbations)
        total = total + jnp.einsum("tik,ij,tjk->k", perturbations, natural_precision, perturbations)
        total = total - jnp.einsum("tik,its,sik->k", zeta, temporal_precision, zeta)
    elif sampling_precision is not None:
        delta = natural_precision - sampling_precision
        total = total + jnp.einsum("tik,ij,tjk->k", perturbations, delta, perturbations)
    return 0.5 * temperature * total

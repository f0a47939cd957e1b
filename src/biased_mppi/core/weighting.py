"""Sample weights: the one place where costs become a new plan.

Shapes: costs [K]; controls, perturbations [T, m, K] (samples last, the rollout's layout);
plan [T, m].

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
are refused by the config for this weighting. (pytorch_mppi keeps only lambda u' Sigma^-1 eps, jax-mppi uses
1/2 eps' Sigma^-1 eps without lambda, faran and the authors' code add nothing: see docs.)

Degenerate costs: NaN counts as +inf. If some cost is -inf, the -inf samples share the weight
equally. If every cost is +inf there are no valid weights: ``ok`` is False, the weights are all zero
and eta is zero; the controller then falls back to its previous plan.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["sanitize_costs", "normalized_weights", "classic_control_cost", "classic_control_cost_of_samples"]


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

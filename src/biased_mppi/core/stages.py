"""One MPPI step as pure stages, shared by ``Controller`` and ``TwoStageController``:

    sample -> rollout -> weigh -> update

How the K samples are made and rolled out is the controller's (one joint stage, or per-agent pools
recombined): it passes them to ``mppi_step`` as one function, ``simulate(key, plan, x, params) ->
Samples``. The rest is the same for both and lives here: the weights from the costs and the
weighting's control-cost term (``weigh``), the new plan, filter, fallback, temperature and shift
(``update``), and the ``StepInfo`` of the K samples. A controller's ``Samples`` (``Samples``
protocol) carries its costs and knows how to average its own sequences, so that no stage has to
materialise them in a common layout.

The pieces both samplers are built from are here too: the Gaussian block (``gaussian_samples``),
an open-loop proposal's sequence (``open_loop_sequence``) and one horizon step of the feedback
proposals inside a rollout (``feedback_inputs``).

Shapes (notation in ``core.config``): plan [T, m], costs [K], weights [K]; samples last.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.core.noise import step_key
from biased_mppi.core.samplers import sample_noise
from biased_mppi.core.stepping import ControllerState, shift_plan
from biased_mppi.core.weighting import ControlCost, normalized_weights, sanitize_costs

__all__ = ["StepInfo", "Samples", "Weighed", "mppi_step", "prepare", "weigh", "update", "first_step_temperature",
           "perturbations", "gaussian_samples", "open_loop_sequence", "feedback_inputs", "ancillary_ok"]


class StepInfo(NamedTuple):
    """What one step saw and decided (returned, never stored).

    costs: [K] S_k, the rollout costs (NaN already turned into +inf).
    control_costs: [K] the weighting's control-cost term (``MPPIConfig.control_cost``; zeros for
      'biased' and for samples with an infinite cost).
    weights: [K] non-negative, summing to 1 (all zero on fallback).
    eta: [] the weight normaliser, sum_k exp(-(S_k - min S)/lambda) (0 on fallback).
    temperature: [] the lambda these weights used.
    best_index: [] int32, the sample with the lowest (weighting) cost.
    sources: [K] int32, which proposal each sample came from: an index into
      ``Controller.source_names`` (the ancillary names, then 'plan', then 'gaussian').
    shares: [P] the total weight of each source (P = len(source_names)); shares[:J] is each ancillary
      controller's influence on the new plan.
    plan: [T, m] the new (un-shifted) plan; plan[0] is the applied input.
    planned_states: [T + 1, n] the new plan rolled out from x (None if ``plan_states`` is off).
    fallback: [] bool, True when no sample was valid (every cost infinite) or the average was not
      finite, and the previous plan was kept.
    sampled_controls: [K, T, m] the clipped sequences (None unless ``record_samples``).
    sampled_states: [K, T + 1, n] their rollouts (None unless ``record_samples``).
    """

    costs: jax.Array
    control_costs: jax.Array
    weights: jax.Array
    eta: jax.Array
    temperature: jax.Array
    best_index: jax.Array
    sources: jax.Array
    shares: jax.Array
    plan: jax.Array
    planned_states: jax.Array | None
    fallback: jax.Array
    sampled_controls: jax.Array | None
    sampled_states: jax.Array | None


class Samples(Protocol):
    """What a controller's sample and rollout stages hand to the shared ones: one step's K samples.

    ``costs``: [K] S_k, NaN and excluded samples (non-finite proposal inputs, discards) already +inf.
    ``average(weights [K]) -> [T, m]``: sum_k w_k V_k over the sequences V_k as applied (clipped).
    ``control_costs(term, plan [T, m], temperature []) -> [K]``: a weighting's term
    (``MPPIConfig.control_cost``) on the K applied sequences, drawn around ``plan``.
    ``recorded() -> (sampled_controls [K, T, m], sampled_states [K, T + 1, n])``: called only with
    ``record_samples``.
    """

    costs: jax.Array

    def average(self, weights): ...

    def control_costs(self, term: ControlCost, plan, temperature): ...

    def recorded(self) -> tuple[Any, Any]: ...


class Weighed(NamedTuple):
    """The weigh stage's result (then the update stage's, zeroed on fallback).

    control_costs: [K]; weights: [K]; eta: []; ok: [] bool, the weights are valid; temperature: [] the
    lambda they used; best_index: [] int32, argmin of S_k plus the control cost.
    """

    control_costs: jax.Array
    weights: jax.Array
    eta: jax.Array
    ok: jax.Array
    temperature: jax.Array
    best_index: jax.Array


# ---------------------------------------------------------------------------------------------- the step
def mppi_step(config, state: ControllerState, x, params, simulate: Callable[..., Samples],
              plan_rollout: Callable[[Any, Any, Any], Any], sources: np.ndarray, num_sources: int):
    """One step: ``simulate`` (the controller's sample and rollout stages), then ``weigh`` and ``update``.

    config: the ``MPPIConfig``; state: the ``ControllerState``; x: [n] the current state.
    simulate: ``simulate(key, plan [T, m], x [n], params) -> Samples`` (the step's noise key, from the
      state's key and step counter; x and plan in the config's dtype).
    plan_rollout: ``plan_rollout(x [n], plan [T, m], params) -> [T + 1, n]`` (used with ``plan_states``).
    sources: [K] int32, the source of each sample; num_sources: P, the number of sources: samples
      0..P-2 are one source each, the rest share the last (``StepInfo.shares``).

    Returns (u [m], next state, ``StepInfo``, the ``Samples``, the weights [K] the average used): a
    controller that derives more from the weights (``TwoStageController``'s per-agent shares) starts
    from these, as its average did, and zeroes the result where ``info.fallback``.
    """
    x, plan, temperature = prepare(config, state, x)
    samples = simulate(step_key(state.key, state.step), plan, x, params)  # counter-based: the key never changes
    weighed = weigh(config, state.step, temperature, plan, samples)
    averaged = weighed.weights
    new_plan, next_state, weighed = update(config, state, plan, samples.average(averaged), weighed)
    weights, leading = weighed.weights, num_sources - 1
    sampled_controls, sampled_states = samples.recorded() if config.record_samples else (None, None)
    info = StepInfo(
        costs=samples.costs,
        control_costs=weighed.control_costs,
        weights=weights,
        eta=weighed.eta,
        temperature=weighed.temperature,
        best_index=weighed.best_index,
        sources=jnp.asarray(sources),
        shares=jnp.concatenate([weights[:leading], jnp.sum(weights[leading:], keepdims=True)]),
        plan=new_plan,
        planned_states=plan_rollout(x, new_plan, params) if config.plan_states else None,
        fallback=~weighed.ok,
        sampled_controls=sampled_controls,
        sampled_states=sampled_states,
    )
    return new_plan[0], next_state, info, samples, averaged


def prepare(config, state: ControllerState, x):
    """(x [n], plan [T, m], temperature []) in the config's dtype; the plan's shape checked."""
    dtype = jnp.dtype(config.dtype)
    plan = jnp.asarray(state.plan, dtype)
    if plan.shape != (config.horizon, config.control_dim):
        raise ValueError(f"state.plan must have shape {(config.horizon, config.control_dim)}, got {plan.shape}")
    return jnp.asarray(x, dtype), plan, jnp.asarray(state.temperature, dtype)


def weigh(config, step, temperature, plan, samples: Samples) -> Weighed:
    """The weights of the K samples from S_k plus the weighting's control-cost term (zero where S_k is
    infinite), at the rule's first-step lambda on step 0 (``first_step_temperature``), else at
    ``temperature``. step: [] int32, the state's step counter."""
    costs = samples.costs
    temperature = first_step_temperature(config.temperature_rule, step, temperature, costs)
    term = config.control_cost  # the weighting's term, bound once with the config (or None)
    if term is None:
        control_costs, total = jnp.zeros_like(costs), costs
    else:
        control_costs = jnp.where(jnp.isfinite(costs), samples.control_costs(term, plan, temperature), 0.0)
        total = costs + control_costs
    weights, eta, ok = normalized_weights(total, temperature)
    best = jnp.argmin(sanitize_costs(total)).astype(jnp.int32)
    return Weighed(control_costs, weights, eta, ok, temperature, best)


def update(config, state: ControllerState, plan, average, weighed: Weighed):
    """The new plan from the weighted average [T, m]: filtered (``plan_filter``) and clipped again;
    kept (``plan``, the previous shifted one) on fallback, where no weight was valid or the average is
    not finite. Returns (new plan [T, m], next state, ``weighed`` with weights and eta zeroed on
    fallback); lambda follows the temperature rule only after a valid step."""
    if config.plan_filter is not None:
        lo, hi = (jnp.asarray(b, plan.dtype) for b in config.bounds)
        average = jnp.clip(config.plan_filter.apply(average), lo, hi)
    ok = weighed.ok & jnp.all(jnp.isfinite(average))
    eta = jnp.where(ok, weighed.eta, 0.0)  # 0 on fallback, even where the weights themselves were valid
    weighed = weighed._replace(weights=jnp.where(ok, weighed.weights, 0.0), eta=eta, ok=ok)
    new_plan = jnp.where(ok, average, plan)
    temperature = weighed.temperature
    next_temperature = jnp.where(ok, config.temperature_rule.update(temperature, eta), temperature)
    next_state = ControllerState(plan=shift_plan(config, new_plan), temperature=next_temperature, key=state.key,
                                 step=state.step + 1)
    return new_plan, next_state, weighed


def first_step_temperature(rule, step, temperature, costs):
    """The lambda [] a step's weights use: ``temperature``, or at step 0 (``step`` int32 []) the rule's
    ``initial_temperature(temperature, costs)`` for a rule whose ``initial`` is ``"auto"``
    (``core.temperature``). costs [K], NaN already +inf. Other rules add nothing to the step."""
    if getattr(rule, "initial", None) != "auto":
        return temperature
    return jax.lax.cond(step == 0, lambda: jnp.asarray(rule.initial_temperature(temperature, costs), temperature.dtype),
                        lambda: temperature)


# ---------------------------------------------------------------------------------------------- sampling pieces
def perturbations(config, z):
    """eps = L z for unit-scale noise z [T, m, N] and Sigma_s = L L' (the square roots of the diagonal
    when Sigma_s is diagonal: no matmul). L is the config's ``noise_factor``, computed once."""
    factor = config.noise_factor
    if factor.ndim == 1:
        return jnp.asarray(factor, z.dtype)[None, :, None] * z
    return jnp.einsum("ij,tjk->tik", jnp.asarray(factor, z.dtype), z)


def gaussian_samples(config, key, plan, num: int):
    """The N = ``num`` perturbed sequences U + L z [T, m, N] around plan U [T, m], z from the config's
    sampler (not yet clipped to the bounds)."""
    z = sample_noise(config.sampler, key, config.horizon, config.control_dim, num).astype(plan.dtype)
    return plan[:, :, None] + perturbations(config, z)


def open_loop_sequence(sequence, horizon: int, control_dim: int, what: str):
    """An open-loop proposal's output as (sequence [T, m], ok []): a [m] input (a scalar when m = 1) is
    held over the horizon; a sequence that is not all finite becomes zeros with ok False (its sample is
    excluded). ``what`` names the proposal in the shape error."""
    T, m = horizon, control_dim
    shapes = ((m,), (T, m), ()) if m == 1 else ((m,), (T, m))
    if sequence.shape not in shapes:
        raise ValueError(f"{what} must return [m] or [T, m] = {(T, m)}, got {sequence.shape}")
    sequence = jnp.broadcast_to(sequence.reshape(-1, m) if sequence.ndim else sequence.reshape(1, 1), (T, m))
    ok = jnp.all(jnp.isfinite(sequence))
    return jnp.where(ok, sequence, 0.0), ok


def feedback_inputs(policies: Sequence, states: Sequence, policy_states: tuple, call: Callable, lo, hi, zero):
    """One horizon step of the feedback proposals, each on its own rollout's state.

    policies: the Jfb feedback proposals; states: each one's state(s) now; policy_states: each one's
    policy state (None when stateless); call: ``call(policy, state, policy_state) -> u`` (stateless) or
    ``(u, policy_state)`` (stateful); lo, hi: [*B, m] the bounds, B the batch of the call (() joint,
    (A,) per agent); zero: [*B, m] zeros clipped to the bounds (computed once, outside the rollout).

    Returns (u [*B, m, Jfb] clipped to the bounds, a non-finite entry replaced by ``zero``, the new
    policy states, ok [*B, Jfb]: the inputs were all finite and so was a stateful policy's state).
    The finite check comes before the clip: an inf must not become a bound.
    """
    batch, m = lo.shape[:-1], lo.shape[-1]
    inputs, new_states, state_ok = [], [], []
    for policy, state, ps in zip(policies, states, policy_states):
        if policy.init is not None:
            u, ps = call(policy, state, ps)
            leaves = [jnp.all(jnp.isfinite(leaf.reshape(*batch, -1)), axis=-1) for leaf in jax.tree.leaves(ps)
                      if jnp.issubdtype(jnp.result_type(leaf), jnp.inexact)]
            state_ok.append(jnp.all(jnp.stack(leaves), axis=0) if leaves else jnp.ones(batch, bool))
        else:
            u = call(policy, state, None)
            state_ok.append(jnp.ones(batch, bool))
        inputs.append(jnp.asarray(u, lo.dtype).reshape(*batch, m))
        new_states.append(ps)
    u = jnp.stack(inputs, axis=-1)
    finite = jnp.isfinite(u)
    ok = jnp.all(finite, axis=-2) & jnp.stack(state_ok, axis=-1)
    return jnp.where(finite, jnp.clip(u, lo[..., None], hi[..., None]), zero[..., None]), tuple(new_states), ok


def ancillary_ok(open_ok, feedback_ok, feedback_index: np.ndarray):
    """[*B, J]: whether each ancillary sample's inputs were usable, from the open-loop check [*B, J]
    (True in the feedback columns) and the feedback proposals' [*B, Jfb] at ``feedback_index``."""
    return open_ok.at[..., feedback_index].set(feedback_ok) if feedback_index.size else open_ok

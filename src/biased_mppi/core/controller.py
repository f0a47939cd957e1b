"""The Biased-MPPI controller: ``init`` and a pure ``step`` that jit, vmap and scan.

One step (paper Sec. III, notes in ``config``):
  1. K input sequences: J from the ancillary controllers (samples 0..J-1, in the given order), the
     un-perturbed shifted plan (sample J, if ``include_plan``) and perturbations V = U + L z of the
     plan U for the rest (z from the config's sampler, Sigma_s = L L'). All are clipped to the bounds.
  2. One batched rollout through the model, feedback policies evaluated on their own rollout's state
     at every horizon step; S_k = sum_t running_cost(x_{t+1}, u_t, t) + terminal_cost(x_T).
  3. Weights from S_k plus the weighting's control-cost term (``core.weighting``), new plan U* = sum_k w_k V_k (the clipped, actually applied
     sequences), optionally filtered (``plan_filter``); apply U*[0]; lambda follows the temperature
     rule; the plan is shifted one step.

Never NaN: a sample whose inputs are not all finite (an ancillary policy returned NaN or inf, checked
before clipping to the bounds) or whose stateful policy's state went non-finite is excluded (cost +inf, weight 0, and its inputs take no part in the
average); NaN costs count as +inf. If no sample is left, or the average is not finite, the step falls
back to the previous (shifted) plan and flags ``info.fallback``.

Called eagerly (no tracers), ``step`` returns the input and the step info as NumPy arrays, read from
two packed buffers (``stepping.Packing``). Under ``jit``, ``vmap`` or ``scan`` it returns JAX arrays
as usual.

Conventions: the model is ``dynamics(x, u, params) -> x_next`` for one state x [n] and input u [m];
``running_cost(x_next, u, t, params) -> scalar`` is charged on the state that u_t leads to (t is
0..T-1); ``terminal_cost(x_T, params) -> scalar`` is optional. The library vectorises them over
samples (internally states are [n, K], samples last). Extension points (the weighting, the
temperature rule, the sampler, the plan filter) are protocols checked by ``MPPIConfig``; rationale
and measurements behind this module's choices: ``docs/core.md``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.core.config import MPPIConfig
from biased_mppi.core.proposals import FeedbackPolicy, OpenLoop
from biased_mppi.core.noise import step_key
from biased_mppi.core.samplers import sample_noise
from biased_mppi.core.stepping import (ControllerState, Packing, SteppingController, check_arity,
                                       check_output_dtype, check_policy_output, check_proposal_arity,
                                       first_step_temperature, perturbations, shift_plan, traced_policy_output)
from biased_mppi.core.weighting import normalized_weights, sanitize_costs

__all__ = ["Controller", "ControllerState", "StepInfo"]

Dynamics = Callable[[Any, Any, Any], Any]
RunningCost = Callable[[Any, Any, Any, Any], Any]
TerminalCost = Callable[[Any, Any], Any]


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


@dataclasses.dataclass(frozen=True, eq=False)
class Controller(SteppingController):
    """A Biased-MPPI (or classic MPPI) controller for one model and cost.

    Args:
      config: the static settings (``MPPIConfig``).
      dynamics: ``f(x [n], u [m], params) -> x_next [n]``.
      running_cost: ``c(x_next [n], u [m], t, params) -> []``.
      terminal_cost: optional ``phi(x_T [n], params) -> []``.
      ancillary: the J ancillary controllers (``FeedbackPolicy`` / ``OpenLoop``), one sample each.

    Use: ``state = ctrl.init(key)``; ``u, state, info = ctrl.step(state, x, params)``. ``step`` is
    pure; called eagerly it checks x and runs a cached jit-compiled step; inside ``jax.jit``,
    ``jax.vmap`` or ``lax.scan`` it traces like any JAX function.
    """

    config: MPPIConfig
    dynamics: Dynamics
    running_cost: RunningCost
    terminal_cost: TerminalCost | None = None
    ancillary: Sequence[FeedbackPolicy | OpenLoop] = ()

    def __post_init__(self):
        cfg = self.config
        if not isinstance(cfg, MPPIConfig):
            raise TypeError("config must be an MPPIConfig")
        for name in ("dynamics", "running_cost"):
            if not callable(getattr(self, name)):
                raise TypeError(f"{name} must be callable")
        if self.terminal_cost is not None and not callable(self.terminal_cost):
            raise TypeError("terminal_cost must be callable or None")
        check_arity("dynamics(x, u, params)", self.dynamics)
        check_arity("running_cost(x_next, u, t, params)", self.running_cost)
        if self.terminal_cost is not None:
            check_arity("terminal_cost(x_T, params)", self.terminal_cost)
        anc = tuple(self.ancillary)
        for a in anc:
            if not isinstance(a, (FeedbackPolicy, OpenLoop)):
                raise TypeError(f"ancillary controllers must be FeedbackPolicy or OpenLoop, got {type(a).__name__}")
            check_proposal_arity(a, isinstance(a, OpenLoop), "x0, params", "x, t, params")
        names = [a.name for a in anc]
        if len(set(names)) != len(names) or {"plan", "gaussian"} & set(names):
            raise ValueError(f"ancillary names must be unique and not 'plan'/'gaussian': {names}")
        j = len(anc)
        if cfg.num_samples < j + 1:
            raise ValueError(
                f"num_samples K={cfg.num_samples} is too small for {j} ancillary controllers: "
                f"K must be at least J + 1 = {j + 1} (one sample each, plus at least one around the plan)"
            )
        object.__setattr__(self, "ancillary", anc)
        sources = list(range(j))
        source_names = names[:]
        if cfg.include_plan:
            source_names.append("plan")
            sources.append(j)
        source_names.append("gaussian")
        sources += [len(source_names) - 1] * (cfg.num_samples - len(sources))
        object.__setattr__(self, "source_names", tuple(source_names))
        object.__setattr__(self, "_sources", np.asarray(sources, dtype=np.int32))
        object.__setattr__(self, "_feedback_index", np.asarray(
            [i for i, a in enumerate(anc) if isinstance(a, FeedbackPolicy)], np.int32))
        self._setup_stepping()

    # ------------------------------------------------------------------ public API
    @property
    def num_ancillary(self) -> int:
        """J."""
        return len(self.ancillary)

    def recording(self) -> Controller:
        """The same controller with ``record_samples=True``: its steps also return every sampled input
        sequence and rollout (``StepInfo.sampled_controls`` / ``sampled_states``). Same model, costs,
        ancillary controllers and settings, so from the same state it takes the same steps."""
        if self.config.record_samples:
            return self
        return dataclasses.replace(self, config=dataclasses.replace(self.config, record_samples=True))

    # ------------------------------------------------------------------ internals
    def _check_ancillary(self, x, params):
        """Trace-time checks of every FeedbackPolicy's output (shape, and a stateful policy's state)."""
        m = self.config.control_dim
        t = jax.ShapeDtypeStruct((), jnp.int32)
        for a in self.ancillary:
            if not isinstance(a, FeedbackPolicy):
                continue
            what = f"FeedbackPolicy {a.name!r}"
            u = traced_policy_output(what, a.policy, a.init, (x, t, params), (x, params),
                                     "policy(x, t, params, state)", "init(x0, params)")
            check_policy_output(what, u, m)

    def _check_model(self, x, u, params):
        """Trace-time checks of the model's and the costs' outputs: shapes, and dtypes the scan can carry."""
        n = self.config.state_dim
        out = jax.eval_shape(self.dynamics, x, u, params)
        if getattr(out, "shape", None) != (n,):
            raise ValueError(f"dynamics(x, u, params) must return shape ({n},), got {getattr(out, 'shape', out)}")
        check_output_dtype("dynamics(x, u, params)", out, x.dtype, exact=True)
        c = jax.eval_shape(self.running_cost, x, u, jnp.int32(0), params)
        if getattr(c, "shape", None) != ():
            raise ValueError(f"running_cost(x, u, t, params) must return a scalar, got shape {getattr(c, 'shape', c)}")
        check_output_dtype("running_cost(x, u, t, params)", c, x.dtype, exact=False)
        if self.terminal_cost is not None:
            c = jax.eval_shape(self.terminal_cost, x, params)
            if getattr(c, "shape", None) != ():
                raise ValueError(f"terminal_cost(x, params) must return a scalar, got shape {getattr(c, 'shape', c)}")
            check_output_dtype("terminal_cost(x, params)", c, x.dtype, exact=False)
        self._check_ancillary(x, params)

    def _sample_controls(self, key, plan, x, params):
        """All K clipped sequences [T, m, K] (feedback columns hold placeholders) and which open-loop
        columns are finite [J] (feedback columns: True here, checked in the rollout)."""
        cfg = self.config
        T, m, K, J = cfg.horizon, cfg.control_dim, cfg.num_samples, self.num_ancillary
        dtype = plan.dtype
        columns, finite = [], []
        for a in self.ancillary:
            if isinstance(a, OpenLoop):
                seq = jnp.asarray(a.sequence(x, params), dtype)
                shapes = ((m,), (T, m), ()) if m == 1 else ((m,), (T, m))
                if seq.shape not in shapes:
                    raise ValueError(f"OpenLoop {a.name!r} must return [m] or [T, m] = {(T, m)}, got {seq.shape}")
                seq = jnp.broadcast_to(seq.reshape(-1, m) if seq.ndim else seq.reshape(1, 1), (T, m))
                ok = jnp.all(jnp.isfinite(seq))
                columns.append(jnp.where(ok, seq, 0.0))
                finite.append(ok)
            else:
                columns.append(jnp.zeros((T, m), dtype))
                finite.append(jnp.asarray(True))
        num_noise = K - J - int(cfg.include_plan)
        if cfg.include_plan:
            columns.append(plan)
        parts = [jnp.stack(columns, axis=-1)] if columns else []
        if num_noise > 0:
            z = sample_noise(cfg.sampler, key, T, m, num_noise).astype(dtype)
            parts.append(plan[:, :, None] + perturbations(cfg, z))
        controls = jnp.concatenate(parts, axis=-1)
        lo, hi = cfg.bounds
        controls = jnp.clip(controls, jnp.asarray(lo, dtype)[None, :, None], jnp.asarray(hi, dtype)[None, :, None])
        return controls, (jnp.stack(finite) if finite else jnp.zeros((0,), bool))

    def _rollout(self, x, controls, params):
        """Batched rollout. controls [T, m, K] (feedback columns are placeholders). Returns (costs [K],
        the feedback policies' inputs [T, m, Jfb] or None, states [T, n, K] of x_1..x_T or None,
        finite [Jfb]: whether each feedback policy's inputs were all finite; non-finite ones are
        replaced by 0 (clipped into the bounds) and the sample is excluded). The feedback inputs are
        not written back into ``controls`` here: a copy of [T, m, K] costs more than the step's small
        corrections for J columns."""
        cfg = self.config
        T, K = cfg.horizon, cfg.num_samples
        lo, hi = (jnp.asarray(b, controls.dtype) for b in cfg.bounds)
        fb_index = self._feedback_index
        feedback = [(int(i), self.ancillary[i]) for i in fb_index]
        f = jax.vmap(self.dynamics, in_axes=(1, 1, None), out_axes=1)
        c = jax.vmap(self.running_cost, in_axes=(1, 1, None, None))
        pstates0 = tuple(a.init(x, params) if a.stateful else None for _, a in feedback)
        n = x.shape[0]
        # The carry holds the n state components as separate [K] rows, re-stacked for the model and
        # split again after it. XLA then cancels each slice(concatenate) pair, so the model's
        # ``jnp.stack`` never materialises; carrying the stacked [n, K] array instead made XLA fuse the
        # model into a concatenate and recompute shared terms per row (measured: 3-4x slower).
        rows0 = tuple(jnp.broadcast_to(x[i], (K,)) for i in range(n))

        zero = jnp.clip(jnp.zeros_like(lo), lo, hi)

        def body(carry, inputs):
            rows, pstates, cost, fb_ok = carry
            states = jnp.stack(rows)  # [n, K]
            u, t = inputs
            fb_u, new_pstates = [], []
            state_ok = []
            for (i, a), ps in zip(feedback, pstates):
                if a.stateful:
                    ui, ps = a.policy(states[:, i], t, params, ps)
                    leaves = [jnp.all(jnp.isfinite(leaf)) for leaf in jax.tree.leaves(ps)
                              if jnp.issubdtype(jnp.result_type(leaf), jnp.inexact)]
                    state_ok.append(jnp.all(jnp.stack(leaves)) if leaves else jnp.asarray(True))
                else:
                    ui = a.policy(states[:, i], t, params)
                    state_ok.append(jnp.asarray(True))
                fb_u.append(jnp.asarray(ui, u.dtype).reshape(u.shape[0]))
                new_pstates.append(ps)
            if feedback:
                fb_u = jnp.stack(fb_u, axis=-1)  # [m, Jfb], before clipping: an inf must not become a bound
                finite = jnp.isfinite(fb_u)
                fb_ok = fb_ok & jnp.all(finite, axis=0) & jnp.stack(state_ok)
                fb_u = jnp.where(finite, jnp.clip(fb_u, lo[:, None], hi[:, None]), zero[:, None])
                u = u.at[:, fb_index].set(fb_u)
            nxt = f(states, u, params)
            cost = cost + c(nxt, u, t, params)
            out = (fb_u if feedback else None, nxt if cfg.record_samples else None)
            return (tuple(nxt[i] for i in range(n)), tuple(new_pstates), cost, fb_ok), out

        carry0 = (rows0, pstates0, jnp.zeros((K,), controls.dtype), jnp.ones((len(feedback),), bool))
        (final, _, cost, fb_ok), (fb_seq, states) = jax.lax.scan(
            body, carry0, (controls, jnp.arange(T, dtype=jnp.int32))
        )
        if self.terminal_cost is not None:
            cost = cost + jax.vmap(self.terminal_cost, in_axes=(1, None))(jnp.stack(final), params)
        return cost, fb_seq, states, fb_ok

    def _plan_rollout(self, x, plan, params):
        """The plan [T, m] rolled out from x: [T + 1, n] (rows carry, as in ``_rollout``)."""
        n = x.shape[0]

        def body(rows, u):
            nxt = self.dynamics(jnp.stack(rows), u, params)
            return tuple(nxt[i] for i in range(n)), nxt

        _, xs = jax.lax.scan(body, tuple(x[i] for i in range(n)), plan)
        return jnp.concatenate([x[None], xs], axis=0)

    def _step(self, state: ControllerState, x, params):
        cfg = self.config
        dtype = jnp.dtype(cfg.dtype)
        x = jnp.asarray(x, dtype)
        plan = jnp.asarray(state.plan, dtype)
        if plan.shape != (cfg.horizon, cfg.control_dim):
            raise ValueError(f"state.plan must have shape {(cfg.horizon, cfg.control_dim)}, got {plan.shape}")
        temperature = jnp.asarray(state.temperature, dtype)
        self._check_model(x, plan[0], params)

        noise_key = step_key(state.key, state.step)  # counter-based: the state's key never changes
        controls, open_ok = self._sample_controls(noise_key, plan, x, params)
        costs, fb_seq, states, fb_ok = self._rollout(x, controls, params)
        costs = sanitize_costs(costs)
        fb_index = self._feedback_index
        if self.num_ancillary:
            anc_ok = open_ok.at[fb_index].set(fb_ok) if fb_index.size else open_ok
            costs = costs.at[: self.num_ancillary].set(jnp.where(anc_ok, costs[: self.num_ancillary], jnp.inf))
        lo, hi = (jnp.asarray(b, dtype) for b in cfg.bounds)
        placeholder = jnp.clip(jnp.zeros_like(lo), lo, hi)  # what the feedback columns of ``controls`` hold
        temperature = first_step_temperature(cfg.temperature_rule, state.step, temperature, costs)

        control_cost = cfg.control_cost  # the weighting's term, bound once with the config (or None)
        if control_cost is None:
            control_costs = jnp.zeros_like(costs)
        else:
            control_costs = control_cost(plan, controls, temperature)
            if fb_index.size:  # the feedback columns' true inputs in place of their placeholders
                control_costs = control_costs.at[fb_index].set(control_cost(plan, fb_seq, temperature))
            control_costs = jnp.where(jnp.isfinite(costs), control_costs, 0.0)
        total = costs + control_costs
        weights, eta, ok = normalized_weights(total, temperature)
        average = jnp.einsum("tmk,k->tm", controls, weights)
        if fb_index.size:  # the feedback columns' true inputs in place of their placeholders
            average = average + jnp.einsum("tmj,j->tm", fb_seq - placeholder[None, :, None], weights[fb_index])
        if cfg.plan_filter is not None:
            average = jnp.clip(cfg.plan_filter.apply(average), lo, hi)
        ok = ok & jnp.all(jnp.isfinite(average))
        weights = jnp.where(ok, weights, 0.0)
        eta = jnp.where(ok, eta, 0.0)  # as documented: 0 on fallback (the weights may have been valid)
        new_plan = jnp.where(ok, average, plan)
        next_temperature = jnp.where(ok, cfg.temperature_rule.update(temperature, eta), temperature)

        sources = jnp.asarray(self._sources)
        leading = self.num_ancillary + int(cfg.include_plan)  # one sample each, then the Gaussian block
        shares = jnp.concatenate([weights[:leading], jnp.sum(weights[leading:], keepdims=True)])
        planned = self._plan_rollout(x, new_plan, params) if cfg.plan_states else None
        if cfg.record_samples:
            if fb_index.size:
                controls = controls.at[:, :, fb_index].set(fb_seq)
            sampled_controls = jnp.transpose(controls, (2, 0, 1))
            sampled_states = jnp.concatenate(
                [jnp.broadcast_to(x[None, :], (cfg.num_samples, 1, x.shape[0])), jnp.transpose(states, (2, 0, 1))],
                axis=1,
            )
        else:
            sampled_controls = sampled_states = None
        info = StepInfo(
            costs=costs,
            control_costs=control_costs,
            weights=weights,
            eta=eta,
            temperature=temperature,
            best_index=jnp.argmin(sanitize_costs(total)).astype(jnp.int32),
            sources=sources,
            shares=shares,
            plan=new_plan,
            planned_states=planned,
            fallback=~ok,
            sampled_controls=sampled_controls,
            sampled_states=sampled_states,
        )
        next_state = ControllerState(
            plan=shift_plan(cfg, new_plan), temperature=next_temperature, key=state.key, step=state.step + 1
        )
        return new_plan[0], next_state, info

    # ------------------------------------------------------------------ eager fast path
    def _make_packing(self) -> Packing:
        cfg = self.config
        T, m, n, K, P = cfg.horizon, cfg.control_dim, cfg.state_dim, cfg.num_samples, len(self.source_names)
        shapes = {"costs": (K,), "control_costs": (K,), "weights": (K,), "eta": (), "temperature": (),
                  "best_index": (), "sources": (K,), "shares": (P,), "plan": (T, m), "fallback": ()}
        if cfg.plan_states:
            shapes["planned_states"] = (T + 1, n)
        if cfg.record_samples:
            shapes.update(sampled_controls=(K, T, m), sampled_states=(K, T + 1, n))
        return Packing(StepInfo, shapes, integer=("best_index", "sources"), boolean=("fallback",))

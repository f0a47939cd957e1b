"""The Biased-MPPI controller: ``init`` and a pure ``step`` that jit, vmap and scan.

One step (paper Sec. III, notes in ``config``):
  1. K input sequences: J from the ancillary controllers (samples 0..J-1, in the given order), the
     un-perturbed shifted plan (sample J, if ``include_plan``) and perturbations V = U + L z of the
     plan U for the rest (z from the config's sampler, Sigma_s = L L'). All are clipped to the bounds.
  2. One batched rollout through the model, feedback policies evaluated on their own rollout's state
     at every horizon step; S_k = sum_t running_cost(x_{t+1}, u_t, t) + terminal_cost(x_T).
  3. Weights from S_k plus the weighting's control-cost term (``core.weighting``), new plan
     U* = sum_k w_k V_k (the clipped, actually applied sequences), optionally filtered
     (``plan_filter``); apply U*[0]; lambda follows the temperature rule; the plan is shifted one step.
Steps 1 and 2 are this module's; step 3 is ``core.stages``, shared with ``TwoStageController``.

Never NaN: a sample whose inputs are not all finite (an ancillary policy returned NaN or inf, checked
before clipping to the bounds) or whose stateful policy's state went non-finite is excluded (cost
+inf, weight 0, and its inputs take no part in the average); NaN costs count as +inf. If no sample
is left, or the average is not finite, the step falls back to the previous (shifted) plan and flags
``info.fallback``.

Called eagerly (no tracers), ``step`` returns the input and the step info as NumPy arrays, read from
two packed buffers (``stepping.Packing``). Under ``jit``, ``vmap`` or ``scan`` it returns JAX arrays
as usual.

Conventions: the model is ``dynamics(x, u, params) -> x_next`` for one state x [n] and input u [m];
``running_cost(x_next, u, t, params) -> scalar`` is charged on the state that u_t leads to (t is
0..T-1); ``terminal_cost(x_T, params) -> scalar`` is optional. The library vectorises them over
samples (internally states are [n, K], samples last). Extension points (the weighting, the
temperature rule, the sampler, the plan filter) are protocols checked by ``MPPIConfig``; ancillary
controllers are ``core.proposals``' protocols, checked here. Rationale and measurements behind this
module's choices: ``docs/core.md``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.core.config import MPPIConfig
from biased_mppi.core.proposals import Proposal, is_open_loop
from biased_mppi.core.stages import (StepInfo, ancillary_ok, feedback_inputs, gaussian_samples, mppi_step,
                                     open_loop_sequence)
from biased_mppi.core.stepping import (ControllerState, Packing, SteppingController, check_arity,
                                       check_output_dtype, check_policy_output, check_proposals,
                                       traced_policy_output)
from biased_mppi.core.weighting import sanitize_costs

__all__ = ["Controller", "ControllerState", "StepInfo"]

Dynamics = Callable[[Any, Any, Any], Any]
RunningCost = Callable[[Any, Any, Any, Any], Any]
TerminalCost = Callable[[Any, Any], Any]


class JointSamples(NamedTuple):
    """``Controller``'s K samples of one step (a ``stages.Samples``).

    costs: [K] S_k, excluded samples +inf.
    controls: [T, m, K] the clipped sequences; the feedback columns hold the clipped zero (placeholder).
    feedback: [T, m, Jfb] the feedback proposals' actual inputs (None without feedback proposals).
    states: [T, n, K] the rollouts' x_1..x_T (None unless ``record_samples``).
    x: [n] the state they start from.
    feedback_index: [Jfb] int32 (NumPy), the feedback proposals' columns.
    placeholder: [m] what the feedback columns of ``controls`` hold.
    """

    costs: jax.Array
    controls: jax.Array
    feedback: jax.Array | None
    states: jax.Array | None
    x: jax.Array
    feedback_index: np.ndarray
    placeholder: jax.Array

    def average(self, weights):
        """sum_k w_k V_k [T, m] for weights [K]."""
        average = jnp.einsum("tmk,k->tm", self.controls, weights)
        if self.feedback_index.size:  # the feedback columns' true inputs in place of their placeholders
            correction = self.feedback - self.placeholder[None, :, None]
            average = average + jnp.einsum("tmj,j->tm", correction, weights[self.feedback_index])
        return average

    def control_costs(self, term, plan, temperature):
        """The term [K] of the K sequences (the feedback columns on their actual inputs)."""
        costs = term(plan, self.controls, temperature)
        if self.feedback_index.size:
            costs = costs.at[self.feedback_index].set(term(plan, self.feedback, temperature))
        return costs

    def recorded(self):
        """(sampled_controls [K, T, m], sampled_states [K, T + 1, n])."""
        controls = self.controls
        if self.feedback_index.size:
            controls = controls.at[:, :, self.feedback_index].set(self.feedback)
        K, n = controls.shape[-1], self.x.shape[0]
        states = jnp.concatenate([jnp.broadcast_to(self.x[None, :], (K, 1, n)), jnp.transpose(self.states, (2, 0, 1))],
                                 axis=1)
        return jnp.transpose(controls, (2, 0, 1)), states


@dataclasses.dataclass(frozen=True, eq=False)
class Controller(SteppingController):
    """A Biased-MPPI (or classic MPPI) controller for one model and cost.

    Args:
      config: the static settings (``MPPIConfig``).
      dynamics: ``f(x [n], u [m], params) -> x_next [n]``.
      running_cost: ``c(x_next [n], u [m], t, params) -> []``.
      terminal_cost: optional ``phi(x_T [n], params) -> []``.
      ancillary: the J ancillary controllers (``FeedbackProposal`` / ``OpenLoopProposal`` serving the
        joint problem, e.g. ``FeedbackPolicy``, ``OpenLoop``), one sample each.

    Use: ``state = ctrl.init(key)``; ``u, state, info = ctrl.step(state, x, params)``. ``step`` is
    pure; called eagerly it checks x and runs a cached jit-compiled step; inside ``jax.jit``,
    ``jax.vmap`` or ``lax.scan`` it traces like any JAX function.
    """

    config: MPPIConfig
    dynamics: Dynamics
    running_cost: RunningCost
    terminal_cost: TerminalCost | None = None
    ancillary: Sequence[Proposal] = ()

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
        anc, feedback_index = check_proposals(self.ancillary, "Controller", per_agent=False,
                                              reserved=("plan", "gaussian"), start="x0, params", step="x, t, params",
                                              num_samples=cfg.num_samples,
                                              room="one sample each, plus at least one around the plan")
        j = len(anc)
        object.__setattr__(self, "ancillary", anc)
        sources = list(range(j))
        source_names = [a.name for a in anc]
        if cfg.include_plan:
            source_names.append("plan")
            sources.append(j)
        source_names.append("gaussian")
        sources += [len(source_names) - 1] * (cfg.num_samples - len(sources))
        object.__setattr__(self, "source_names", tuple(source_names))
        object.__setattr__(self, "_sources", np.asarray(sources, dtype=np.int32))
        object.__setattr__(self, "_feedback_index", feedback_index)
        self._setup_stepping()

    # ------------------------------------------------------------------ public API
    def recording(self) -> Controller:
        """The same controller with ``record_samples=True``: its steps also return every sampled input
        sequence and rollout (``StepInfo.sampled_controls`` / ``sampled_states``). Same model, costs,
        ancillary controllers and settings, so from the same state it takes the same steps."""
        if self.config.record_samples:
            return self
        return dataclasses.replace(self, config=dataclasses.replace(self.config, record_samples=True))

    # ------------------------------------------------------------------ the step: stages.mppi_step
    def _step(self, state: ControllerState, x, params):
        u, next_state, info, _, _ = mppi_step(self.config, state, x, params, self._simulate, self._plan_rollout,
                                              self._sources, len(self.source_names))
        return u, next_state, info

    def _simulate(self, key, plan, x, params) -> JointSamples:
        """The sample and rollout stages: K clipped sequences, one batched rollout, the ancillary
        samples whose inputs were not all finite excluded (cost +inf)."""
        self._check_model(x, plan[0], params)
        controls, open_ok = self._sample_controls(key, plan, x, params)
        costs, feedback, states, feedback_ok = self._rollout(x, controls, params)
        costs = sanitize_costs(costs)
        j = self.num_ancillary
        if j:
            ok = ancillary_ok(open_ok, feedback_ok, self._feedback_index)
            costs = costs.at[:j].set(jnp.where(ok, costs[:j], jnp.inf))
        lo, hi = (jnp.asarray(b, plan.dtype) for b in self.config.bounds)
        return JointSamples(costs, controls, feedback, states, x, self._feedback_index,
                            jnp.clip(jnp.zeros_like(lo), lo, hi))

    # ------------------------------------------------------------------ trace-time checks
    def _check_ancillary(self, x, params):
        """Trace-time checks of every feedback proposal's output (shape, and a stateful policy's state)."""
        m = self.config.control_dim
        t = jax.ShapeDtypeStruct((), jnp.int32)
        for i in self._feedback_index:
            a = self.ancillary[i]
            what = f"{type(a).__name__} {a.name!r}"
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

    # ------------------------------------------------------------------ sample and rollout
    def _sample_controls(self, key, plan, x, params):
        """All K clipped sequences [T, m, K] (feedback columns hold placeholders) and which open-loop
        columns are finite [J] (feedback columns: True here, checked in the rollout)."""
        cfg = self.config
        T, m, K, J = cfg.horizon, cfg.control_dim, cfg.num_samples, self.num_ancillary
        dtype = plan.dtype
        columns, finite = [], []
        for a in self.ancillary:
            if is_open_loop(a):
                seq, ok = open_loop_sequence(jnp.asarray(a.sequence(x, params), dtype), T, m,
                                             f"{type(a).__name__} {a.name!r}")
            else:
                seq, ok = jnp.zeros((T, m), dtype), jnp.asarray(True)
            columns.append(seq)
            finite.append(ok)
        num_noise = K - J - int(cfg.include_plan)
        if cfg.include_plan:
            columns.append(plan)
        parts = [jnp.stack(columns, axis=-1)] if columns else []
        if num_noise > 0:
            parts.append(gaussian_samples(cfg, key, plan, num_noise))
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
        feedback = [self.ancillary[i] for i in fb_index]
        columns = [int(i) for i in fb_index]
        f = jax.vmap(self.dynamics, in_axes=(1, 1, None), out_axes=1)
        c = jax.vmap(self.running_cost, in_axes=(1, 1, None, None))
        pstates0 = tuple(None if a.init is None else a.init(x, params) for a in feedback)
        n = x.shape[0]
        # The state rides in the carry as n separate [K] rows, so that XLA cancels the model's stack
        # against them instead of recomputing shared terms per row (docs/core.md).
        rows0 = tuple(jnp.broadcast_to(x[i], (K,)) for i in range(n))
        zero = jnp.clip(jnp.zeros_like(lo), lo, hi)

        def body(carry, inputs):
            rows, pstates, cost, fb_ok = carry
            states = jnp.stack(rows)  # [n, K]
            u, t = inputs
            fb_u = None
            if feedback:
                def call(a, state, ps):
                    return a.policy(state, t, params) if a.init is None else a.policy(state, t, params, ps)

                fb_u, pstates, ok = feedback_inputs(feedback, [states[:, i] for i in columns], pstates, call, lo, hi,
                                                    zero)
                fb_ok = fb_ok & ok
                u = u.at[:, fb_index].set(fb_u)
            nxt = f(states, u, params)
            cost = cost + c(nxt, u, t, params)
            out = (fb_u, nxt if cfg.record_samples else None)
            return (tuple(nxt[i] for i in range(n)), pstates, cost, fb_ok), out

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

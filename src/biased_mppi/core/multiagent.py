"""Two-stage multi-agent sampling (IA-MPPI, Streichenberg et al. 2023, Alg. 1) with ancillary proposals.

A agents with the same dynamics own slices of the joint state and input: agent a owns state rows
[a n_a, (a + 1) n_a) and inputs [a m_a, (a + 1) m_a) (n = A n_a, m = A m_a). The cost splits into a
per-agent part, charged on the agent's own rollout, and an interaction part on the joint state.
Rationale, diagnostics and measurements: ``docs/multiagent.md``.

One step of ``TwoStageController`` (K = ``config.num_samples``, J ancillary controllers):
  1. the joint plan U [T, m] (shifted after every step, as in ``Controller``);
  2. stage 1, per agent a, a pool of K per-agent samples: pool index j < J is ancillary controller j
     serving agent a (``AgentFeedbackPolicy`` evaluated closed loop on agent a's own rollout, or
     ``AgentOpenLoop``), index J the agent's slice of U, the rest U_a + L_a z (z from the config's
     sampler, L_a L_a' = agent a's block of Sigma_s), all clipped to the agent's bounds. Every agent
     is rolled out alone (agents and samples batched, one ``lax.scan`` over T) and charged its own
     cost S_{a,k} = sum_t agent_cost(x_{a,t+1}, u_{a,t}, t, a, params) + agent_terminal_cost(x_{a,T}).
     (a, k) is *discarded* when S_{a,k} is not finite or >= ``discard_threshold``, when ``discard``
     is true at some step (e.g. on land), or when its inputs are not all finite (an ancillary policy
     returned NaN or inf, checked before clipping) or its stateful policy's state went non-finite
     (as in ``Controller``). The others are agent a's survivors.
  3. stage 2, K joint samples. Samples 0..J-1: ancillary controller j for every agent (pool index j
     for all agents); sample J: the plan (pool index J for all); samples J+1..K-1 are recombinations:
     each agent's pool index is drawn independently and uniformly among that agent's survivors
     (ancillary and plan parts included, so one agent's braking can meet another's go-to-goal). A
     joint sample stacks the stored per-agent rollouts: nothing is simulated again.
  4. S_k = sum_a S_{a, k_a} + sum_t interaction_cost(x_{t+1}, t, params)
     + interaction_terminal_cost(x_T, params), x the stacked joint state [n]. A fixed sample
     (0..J) with a discarded part costs +inf (weight 0); NaN counts as +inf.
  5. The shared stages (``core.stages``, as in ``Controller``): weights from S_k plus the weighting's
     control-cost term on the K joint sequences V_k (the chosen, clipped, actually applied per-agent
     sequences, stacked), lambda by the temperature rule, U* = sum_k w_k V_k, optional
     ``plan_filter``; U*[0] is applied.

No survivor: if every pool sample of agent a is discarded, agent a is *pinned* to its un-perturbed
plan slice (pool index J) in every joint sample that can still be valid (sample J and all
recombinations), ``info.agent_fallback[a]`` is set, and its own cost enters S_k as S_{a,J} where
finite and 0 otherwise. Being the same in all those samples, that term cannot change the weights, so
the others still plan around agent a's shifted plan. If no joint sample is valid, or the average is
not finite, the step keeps the shifted plan and sets ``info.fallback``, as ``Controller`` does.
No cost, weight, input or plan returned is NaN.

Conventions: ``agent_dynamics(x_a [n_a], u_a [m_a], params) -> [n_a]``; ``agent_cost(x_a_next,
u_a, t, agent, params) -> []`` (agent: int32 [], which agent; t: 0..T-1);
``agent_terminal_cost(x_a_T, agent, params)``; ``discard(x_a_next, u_a, t, agent, params) -> bool``;
``interaction_cost(x_next [n], t, params) -> []``; ``interaction_terminal_cost(x_T [n], params)``.
Per-agent outputs are [A, K] (agents leading, samples last); inside, the stage-1 rollout batches the
(agent, sample) pairs as the columns a K + k of [n_a, A K], the layout of ``Controller``'s rollout.
The ancillary controllers are per-agent proposals (``core.proposals``, ``per_agent = True``).

``step`` behaves like ``Controller.step``: pure, jit / vmap / scan-able, and called eagerly it returns
NumPy arrays read from two packed buffers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.core.config import MPPIConfig
from biased_mppi.core.noise import step_key
from biased_mppi.core.proposals import (AgentAncillary, AgentFeedbackPolicy, AgentOpenLoop, Proposal, agent_constant,
                                        is_open_loop)
from biased_mppi.core.stages import (StepInfo, ancillary_ok, feedback_inputs, gaussian_samples, mppi_step,
                                     open_loop_sequence)
from biased_mppi.core.stepping import (ControllerState, Packing, SteppingController, check_arity,
                                       check_output_dtype, check_policy_output, check_proposals,
                                       traced_policy_output)
from biased_mppi.core.weighting import sanitize_costs

__all__ = ["TwoStageController", "TwoStageInfo", "TwoStageSamples", "AgentFeedbackPolicy", "AgentOpenLoop",
           "agent_constant", "AgentAncillary"]


# ---------------------------------------------------------------------------------------------- info
_TWO_STAGE_FIELDS = [
    ("agent_costs", jax.Array), ("agent_valid", jax.Array), ("survivors", jax.Array), ("agent_fallback", jax.Array),
    ("choices", jax.Array), ("interaction_costs", jax.Array), ("agent_shares", jax.Array),
    ("agent_controls", jax.Array | None), ("agent_states", jax.Array | None),
]


class TwoStageInfo(NamedTuple("_TwoStageFields", [*StepInfo.__annotations__.items(), *_TWO_STAGE_FIELDS])):
    """What one two-stage step saw and decided: ``StepInfo``'s fields first, with their meaning for the
    K joint samples (``sources`` index ``source_names``: ancillary j for sample j, 'plan' for sample J,
    then 'recombined'; ``control_costs``: the weighting's term on the joint sequences;
    ``sampled_controls`` / ``sampled_states``: the joint samples), then the two stages':

    agent_costs: [A, K] S_{a,k} of every pool sample (NaN -> +inf; discarded ones too).
    agent_valid: [A, K] bool, the survivors of stage 1.
    survivors: [A] int32, survivors per agent.
    agent_fallback: [A] bool, agent a had no survivor and was pinned to its plan slice.
    choices: [K, A] int32, the pool index of agent a's part of joint sample k.
    interaction_costs: [K] the interaction part of S_k.
    agent_shares: [A, P] agent a's weight by the source of its part (``agent_source_names``:
      ancillary j, 'plan', 'gaussian'): how much its braking, go-to-goal, ... sequences count,
      alone or recombined.
    agent_controls: [A, K, T, m_a], agent_states: [A, K, T + 1, n_a] the stage-1 pools (record_samples).
    """

    __slots__ = ()


class TwoStageSamples(NamedTuple):
    """``TwoStageController``'s K joint samples of one step (a ``stages.Samples``), with the stage-1
    pools they are stacked from.

    costs: [K] the joint costs S_k (+inf: invalid).
    fixed: [T, A, m_a, J + 1] the pools' fixed columns as applied (ancillary, then the plan).
    noisy: [T, A m_a, K - J - 1] the pools' perturbed columns, clipped (None if K = J + 1).
    choices: [A, K] int32, the pool index of each agent's part of each joint sample.
    rows: the n_a stage-1 trajectory rows [T, A K] of x_1..x_T (column a K + k: agent a, pool sample k).
    xa: [A, n_a] the agents' states now.
    own: [A, K] S_{a,k}; valid: [A, K] the survivors; survivors: [A]; agent_fallback: [A] (pinned);
    interaction: [K] the interaction part of S_k.
    """

    costs: jax.Array
    fixed: jax.Array
    noisy: jax.Array | None
    choices: jax.Array
    rows: tuple
    xa: jax.Array
    own: jax.Array
    valid: jax.Array
    survivors: jax.Array
    agent_fallback: jax.Array
    interaction: jax.Array

    def agent_weights(self, weights):
        """[A, K]: each pool sample's total weight over the joint samples that chose it (weights [K])."""
        A, K = self.choices.shape
        return jnp.zeros((A, K), weights.dtype).at[jnp.arange(A)[:, None], self.choices].add(weights[None, :])

    def average(self, weights):
        """sum_k w_k V_k [T, A m_a]: per agent, its pool columns weighted by ``agent_weights``."""
        T, A, m, fixed_width = self.fixed.shape
        agent_weights = self.agent_weights(weights)
        # The fixed columns, then the perturbed ones as one [A m, K - J - 1] x [K - J - 1, A] product per step
        # (in a scan, the pool read in place) and its diagonal in the agents: see docs/multiagent.md.
        average = jnp.einsum("tamj,aj->tam", self.fixed, agent_weights[:, :fixed_width])
        if self.noisy is not None:
            w_noise = agent_weights[:, fixed_width:].T  # [K - J - 1, A]

            def weighted(carry, t):
                return carry, jax.lax.dynamic_index_in_dim(self.noisy, t, 0, keepdims=False) @ w_noise

            _, product = jax.lax.scan(weighted, None, jnp.arange(T))  # [T, A m, A]
            product = product.reshape(T, A, m, A)
            average = average + jnp.transpose(jnp.diagonal(product, axis1=1, axis2=3), (0, 2, 1))
        return average.reshape(T, A * m)

    def _pool(self):
        """Every agent's K pool sequences [T, A, m_a, K]."""
        T, A, m, _ = self.fixed.shape
        return self.fixed if self.noisy is None else jnp.concatenate([self.fixed, self.noisy.reshape(T, A, m, -1)], -1)

    def control_costs(self, term, plan, temperature):
        """The term [K] of the joint sequences, each agent's chosen pool sequence stacked ([T, A m_a, K])."""
        pool = self._pool()
        T, A, m, K = pool.shape
        joint = jnp.take_along_axis(pool, jnp.broadcast_to(self.choices[None, :, None, :], pool.shape), axis=3)
        return term(plan, joint.reshape(T, A * m, K), temperature)

    def pools(self):
        """(agent_controls [A, K, T, m_a], agent_states [A, K, T + 1, n_a]): the stage-1 pools."""
        pool = self._pool()
        T, A, m, K = pool.shape
        n = len(self.rows)
        traj = jnp.transpose(jnp.stack(self.rows, axis=-1).reshape(T, A, K, n), (1, 2, 0, 3))  # [A, K, T, n]
        states = jnp.concatenate([jnp.broadcast_to(self.xa[:, None, None, :], (A, K, 1, n)), traj], axis=2)
        return jnp.transpose(pool, (1, 3, 0, 2)), states

    def recorded(self):
        """(sampled_controls [K, T, A m_a], sampled_states [K, T + 1, A n_a]): the joint samples."""
        agent_controls, agent_states = self.pools()
        A, K, T, m = agent_controls.shape
        n = agent_states.shape[-1]
        pick = jax.vmap(lambda arr, idx: arr[idx])  # per agent: [K, ...] gathered by choices [K]
        controls = jnp.transpose(pick(agent_controls, self.choices), (1, 2, 0, 3)).reshape(K, T, A * m)
        states = jnp.transpose(pick(agent_states, self.choices), (1, 2, 0, 3)).reshape(K, T + 1, A * n)
        return controls, states


_CALLS = ("agent_dynamics(x_a, u_a, params)", "agent_cost(x_a, u_a, t, agent, params)",
          "agent_terminal_cost(x_a, agent, params)", "discard(x_a, u_a, t, agent, params)",
          "interaction_cost(x, t, params)", "interaction_terminal_cost(x, params)")
"""How the controller calls each user function (checked by signature at construction, by output when traced)."""

_INT_FIELDS = ("best_index", "sources", "fallback", "agent_valid", "survivors", "agent_fallback", "choices")
_BOOL_FIELDS = ("fallback", "agent_valid", "agent_fallback")


# ---------------------------------------------------------------------------------------------- planner
@dataclasses.dataclass(frozen=True, eq=False)
class TwoStageController(SteppingController):
    """A two-stage multi-agent Biased-MPPI planner (module docstring), with ``Controller``'s interface.

    Args:
      config: the joint problem (state_dim = A n_a, control_dim = A m_a, Sigma_s block-diagonal by
        agent, joint bounds, include_plan True); any weighting, its control-cost term charged on the
        joint sequences.
      num_agents: A.
      agent_dynamics: ``f(x_a [n_a], u_a [m_a], params) -> [n_a]``, the same for every agent.
      agent_cost: ``c(x_a_next, u_a, t, agent, params) -> []``.
      interaction_cost: optional ``c(x_next [n], t, params) -> []`` on the stacked joint state.
      agent_terminal_cost: optional ``phi(x_a_T, agent, params) -> []``.
      interaction_terminal_cost: optional ``phi(x_T [n], params) -> []``.
      discard: optional ``d(x_a_next, u_a, t, agent, params) -> bool``; true at any step discards the
        agent's sample (a hard constraint, e.g. a vessel on land).
      discard_threshold: a pool sample with S_{a,k} >= this is discarded (IA-MPPI: the map collision
        cost); default +inf (only non-finite costs).
      ancillary: the J per-agent proposals (``AgentFeedbackPolicy`` / ``AgentOpenLoop``, or any
        ``core.proposals`` protocol object with ``per_agent = True``), one per-agent sample each for
        every agent, and one joint sample each (every agent on it).

    Use: ``state = ctrl.init(key)``; ``u, state, info = ctrl.step(state, x, params)`` (u [m], info a
    ``TwoStageInfo``). ``dynamics`` is the joint model ``f(x [n], u [m], params)`` (for closed loops).
    """

    config: MPPIConfig
    num_agents: int
    agent_dynamics: Callable[[Any, Any, Any], Any]
    agent_cost: Callable[..., Any]
    interaction_cost: Callable[..., Any] | None = None
    agent_terminal_cost: Callable[..., Any] | None = None
    interaction_terminal_cost: Callable[..., Any] | None = None
    discard: Callable[..., Any] | None = None
    discard_threshold: float = math.inf
    ancillary: Sequence[Proposal] = ()

    def __post_init__(self):
        cfg = self.config
        if not isinstance(cfg, MPPIConfig):
            raise TypeError("config must be an MPPIConfig")
        a = self.num_agents
        if isinstance(a, bool) or not isinstance(a, (int, np.integer)) or a < 1:
            raise ValueError(f"num_agents must be a positive integer, got {a!r}")
        a = int(a)
        object.__setattr__(self, "num_agents", a)
        if cfg.state_dim % a or cfg.control_dim % a:
            raise ValueError(
                f"the joint state_dim ({cfg.state_dim}) and control_dim ({cfg.control_dim}) must be num_agents "
                f"({a}) times the per-agent sizes; they do not divide evenly: make them A * n_a and A * m_a"
            )
        for name in ("agent_dynamics", "agent_cost"):
            if not callable(getattr(self, name)):
                raise TypeError(f"{name} must be callable")
        for name in ("interaction_cost", "agent_terminal_cost", "interaction_terminal_cost", "discard"):
            if getattr(self, name) is not None and not callable(getattr(self, name)):
                raise TypeError(f"{name} must be callable or None")
        for call in _CALLS:
            fn = getattr(self, call[: call.index("(")])
            if fn is not None:
                check_arity(call, fn)
        if not cfg.include_plan:
            raise ValueError("TwoStageController needs include_plan=True: the plan sample is what an agent without "
                             "survivors is pinned to")
        try:
            threshold = float(self.discard_threshold)
        except (TypeError, ValueError):
            raise ValueError(f"discard_threshold must be a number (a pool sample whose own cost reaches it is "
                             f"discarded; math.inf: only non-finite costs), got {self.discard_threshold!r}") from None
        if math.isnan(threshold):
            raise ValueError("discard_threshold must be a number (use math.inf to discard only non-finite costs)")
        object.__setattr__(self, "discard_threshold", threshold)
        m_a = cfg.control_dim // a
        cov = cfg.sampling_cov
        block = np.kron(np.eye(a), np.ones((m_a, m_a))).astype(bool)
        if np.any(cov[~block] != 0):
            raise ValueError(
                "noise_cov (Sigma_s) must be block-diagonal by agent (agents are perturbed independently in "
                f"stage 1): it has non-zero entries between agents' {m_a}-input blocks"
            )
        anc, feedback_index = check_proposals(self.ancillary, "TwoStageController", per_agent=True,
                                              reserved=("plan", "gaussian", "recombined"), start="x_a0, agent, params",
                                              step="x_a, t, agent, params", num_samples=cfg.num_samples,
                                              room="one joint sample each, plus the plan sample")
        names = [p.name for p in anc]
        j = len(anc)
        object.__setattr__(self, "ancillary", anc)
        object.__setattr__(self, "source_names", (*names, "plan", "recombined"))
        object.__setattr__(self, "agent_source_names", (*names, "plan", "gaussian"))
        sources = np.full(cfg.num_samples, j + 1, np.int32)
        sources[: j + 1] = np.arange(j + 1)
        object.__setattr__(self, "_sources", sources)
        object.__setattr__(self, "_feedback_index", feedback_index)
        self._setup_stepping()

    # ------------------------------------------------------------------ public API
    @property
    def agent_state_dim(self) -> int:
        """n_a."""
        return self.config.state_dim // self.num_agents

    @property
    def agent_control_dim(self) -> int:
        """m_a."""
        return self.config.control_dim // self.num_agents

    @property
    def dynamics(self):
        """The joint model ``f(x [n], u [m], params) -> [n]`` (every agent's dynamics on its slice)."""
        a, n, m = self.num_agents, self.agent_state_dim, self.agent_control_dim
        f = jax.vmap(self.agent_dynamics, in_axes=(0, 0, None))

        def joint(x, u, params=None):
            return f(jnp.reshape(x, (a, n)), jnp.reshape(u, (a, m)), params).reshape(a * n)

        return joint

    # ------------------------------------------------------------------ checks (trace time)
    def _check_model(self, xa, ua, params):
        n, m = self.agent_state_dim, self.agent_control_dim
        agent = jax.ShapeDtypeStruct((), jnp.int32)
        t = jax.ShapeDtypeStruct((), jnp.int32)
        out = jax.eval_shape(self.agent_dynamics, xa, ua, params)
        if getattr(out, "shape", None) != (n,):
            raise ValueError(f"agent_dynamics(x_a, u_a, params) must return one agent's state of shape ({n},) "
                             f"(state_dim / num_agents), got {getattr(out, 'shape', out)}")
        check_output_dtype("agent_dynamics(x_a, u_a, params)", out, xa.dtype, exact=True)
        xj = jax.ShapeDtypeStruct((self.config.state_dim,), xa.dtype)
        arguments = {"agent_cost": (xa, ua, t, agent, params), "agent_terminal_cost": (xa, agent, params),
                     "discard": (xa, ua, t, agent, params), "interaction_cost": (xj, t, params),
                     "interaction_terminal_cost": (xj, params)}
        for call in _CALLS[1:]:
            name = call[: call.index("(")]
            fn = getattr(self, name)
            if fn is None:
                continue
            c = jax.eval_shape(fn, *arguments[name])
            if getattr(c, "shape", None) != ():
                raise ValueError(f"{call} must return a scalar, got shape {getattr(c, 'shape', c)}")
            if name == "discard":
                if jnp.dtype(c.dtype) != jnp.bool_:
                    raise ValueError(f"{call} must return a bool (True discards the agent's sample), got {c.dtype}: "
                                     "return a comparison, e.g. jnp.linalg.norm(x_a[:2] - obstacle) < radius")
            else:
                check_output_dtype(call, c, xa.dtype, exact=False)
        for i in self._feedback_index:
            p = self.ancillary[i]
            what = f"{type(p).__name__} {p.name!r}"
            u = traced_policy_output(what, p.policy, p.init, (xa, t, agent, params), (xa, agent, params),
                                     "policy(x_a, t, agent, params, state)", "init(x_a0, agent, params)")
            check_policy_output(what, u, m, "one agent's input")

    # ------------------------------------------------------------------ stage 1
    def _pools(self, key, plan, xa, params):
        """Every agent's K clipped pool sequences in two parts: the J + 1 fixed ones [T, A, m_a, J + 1]
        (ancillary, feedback columns holding placeholders, then the plan) and the K - J - 1 perturbed ones
        [T, A, m_a, K - J - 1] (None if K = J + 1); and whether each open-loop column is finite [A, J]
        (feedback columns: True here). The parts stay apart: the rollout joins them one step at a time,
        where the join costs nothing, instead of copying the whole pool up front."""
        cfg = self.config
        T, K, J, A = cfg.horizon, cfg.num_samples, self.num_ancillary, self.num_agents
        m = self.agent_control_dim
        dtype = plan.dtype
        agents = jnp.arange(A, dtype=jnp.int32)
        lo, hi = (jnp.asarray(b, dtype) for b in cfg.bounds)
        columns, finite = [], []
        for p in self.ancillary:
            if is_open_loop(p):
                what = f"{type(p).__name__} {p.name!r}, per agent,"

                def sequence(x0, agent, p=p, what=what):
                    return open_loop_sequence(jnp.asarray(p.sequence(x0, agent, params), dtype), T, m, what)

                seq, ok = jax.vmap(sequence)(xa, agents)  # [A, T, m_a], [A]
                columns.append(jnp.transpose(seq, (1, 0, 2)).reshape(T, A * m))
                finite.append(ok)
            else:
                columns.append(jnp.zeros((T, A * m), dtype))
                finite.append(jnp.ones((A,), bool))
        columns.append(plan)
        fixed = jnp.clip(jnp.stack(columns, axis=-1), lo[None, :, None], hi[None, :, None])  # [T, A m, J + 1]
        noisy = None
        if K > J + 1:
            # One draw for the joint input, split by agent: the perturbations the single joint stage draws from
            # this key (Sigma_s block-diagonal: so is its factor). Kept in the sampler's layout [T, A m, K]: any
            # other order makes XLA run the generator in that order (docs/multiagent.md).
            noisy = jnp.clip(gaussian_samples(cfg, key, plan, K - J - 1), lo[None, :, None], hi[None, :, None])
        open_ok = jnp.stack(finite, axis=1) if finite else jnp.zeros((A, 0), bool)
        return fixed.reshape(T, A, m, J + 1), noisy, open_ok

    def _stage1(self, xa, fixed, noisy, params):
        """Every agent alone over its pool. xa [A, n_a]; fixed, noisy: the pool's parts (``_pools``). Returns
        (own costs [A, K], the fixed columns' applied inputs [T, A, m_a, J + 1] (feedback ones filled in),
        trajectories: n_a rows [T, A K] of x_1..x_T (column a K + k: agent a, pool sample k), flagged
        [A, K]: discarded by ``discard``, fb_ok [A, Jfb]: feedback inputs all finite)."""
        cfg = self.config
        T, K, A = cfg.horizon, cfg.num_samples, self.num_agents
        n, m = self.agent_state_dim, self.agent_control_dim
        dtype = fixed.dtype
        lo, hi = (jnp.asarray(b, dtype).reshape(A, m) for b in cfg.bounds)
        zero = jnp.clip(jnp.zeros_like(lo), lo, hi)  # [A, m]
        agents = jnp.arange(A, dtype=jnp.int32)
        fb_index = self._feedback_index
        feedback = [self.ancillary[i] for i in fb_index]
        columns = [int(i) for i in fb_index]
        # The model sees every (agent, sample) pair as one column of [n, A K], exactly the layout of
        # ``Controller._rollout`` (vmapped over two axes, XLA copied the state at every RK stage); costs see
        # [n, A, K], vmapped over samples and agents with the agent index.
        f = jax.vmap(self.agent_dynamics, in_axes=(1, 1, None), out_axes=1)

        def per_agent(fn):
            return jax.vmap(jax.vmap(fn, in_axes=(1, 1, None, None, None)), in_axes=(1, 1, None, 0, None))

        c = per_agent(self.agent_cost)
        d = None if self.discard is None else per_agent(self.discard)
        pstates0 = tuple(None if p.init is None else jax.vmap(p.init, in_axes=(0, 0, None))(xa, agents, params)
                         for p in feedback)
        # The n state components as separate [A K] rows in the carry (see ``Controller._rollout``).
        rows0 = tuple(jnp.repeat(xa[:, i], K) for i in range(n))

        def body(carry, inputs):
            rows, pstates, cost, flagged, fb_ok = carry
            states = jnp.stack(rows)  # [n, A K]
            fixed_t, t = inputs  # [A, m, J + 1]
            # Read in place rather than scanned over: batched, the pool is ego-major and scanning over T
            # first copied all of it into T-major order.
            noisy_t = None if noisy is None else jax.lax.dynamic_index_in_dim(noisy, t, 0, keepdims=False)  # [A m, N]
            if feedback:
                def call(p, xs, ps):  # xs [A, n_a]: the agents' states on this policy's pool column
                    if p.init is None:
                        return jax.vmap(lambda x_, a_: p.policy(x_, t, a_, params))(xs, agents)
                    return jax.vmap(lambda x_, a_, s_: p.policy(x_, t, a_, params, s_))(xs, agents, ps)

                by_agent = states.reshape(n, A, K)
                fb_u, pstates, ok = feedback_inputs(feedback, [by_agent[:, :, i].T for i in columns], pstates, call,
                                                    lo, hi, zero)  # [A, m, Jfb]
                fb_ok = fb_ok & ok
                fixed_t = fixed_t.at[:, :, fb_index].set(fb_u)
            u = fixed_t if noisy_t is None else jnp.concatenate([fixed_t, noisy_t.reshape(A, m, -1)], axis=-1)
            u_rows = [u[:, j].reshape(A * K) for j in range(m)]
            nxt = f(states, jnp.stack(u_rows), params)  # [n, A K]
            new_rows = tuple(nxt[i] for i in range(n))
            # The costs see [n, A, K] and [m, A, K] stacked from the rows (not reshaped from nxt): XLA then
            # cancels every slice against its stack and never materialises the state (docs/multiagent.md).
            x3 = jnp.stack([r.reshape(A, K) for r in new_rows])
            u3 = jnp.stack([r.reshape(A, K) for r in u_rows])
            cost = cost + c(x3, u3, t, agents, params)
            if d is not None:
                flagged = flagged | d(x3, u3, t, agents, params)
            return (new_rows, pstates, cost, flagged, fb_ok), (fixed_t, new_rows)

        carry0 = (rows0, pstates0, jnp.zeros((A, K), dtype), jnp.zeros((A, K), bool),
                  jnp.ones((A, len(feedback)), bool))
        (final, _, cost, flagged, fb_ok), (fixed_seq, rows) = jax.lax.scan(
            body, carry0, (fixed, jnp.arange(T, dtype=jnp.int32)))
        if self.agent_terminal_cost is not None:
            phi = jax.vmap(jax.vmap(self.agent_terminal_cost, in_axes=(1, None, None)), in_axes=(1, 0, None))
            cost = cost + phi(jnp.stack(final).reshape(n, A, K), agents, params)
        return cost, fixed_seq, rows, flagged, fb_ok

    # ------------------------------------------------------------------ stage 2
    def _choose(self, key, usable):
        """Pool indices [A, K]: j for the fixed samples j <= J, then each agent's draws uniform among its
        usable pool indices (usable [A, K], at least one True per agent)."""
        K, J, A = self.config.num_samples, self.num_ancillary, self.num_agents
        fixed = jnp.broadcast_to(jnp.arange(J + 1, dtype=jnp.int32)[None], (A, J + 1))
        num = K - J - 1
        if num == 0:
            return fixed
        count = jnp.sum(usable, axis=1, dtype=jnp.int32)  # [A], >= 1
        # The usable indices of each agent first, in order (a scatter of K per agent; no sort).
        slot = jnp.where(usable, jnp.cumsum(usable, axis=1, dtype=jnp.int32) - 1, K)
        rows = jnp.broadcast_to(jnp.arange(A)[:, None], (A, K))
        compact = jnp.zeros((A, K), jnp.int32).at[rows, slot].set(
            jnp.broadcast_to(jnp.arange(K, dtype=jnp.int32), (A, K)), mode="drop")
        draw = jax.random.randint(key, (A, num), 0, count[:, None], dtype=jnp.int32)
        return jnp.concatenate([fixed, jnp.take_along_axis(compact, draw, axis=1)], axis=1)

    def _interaction(self, rows, choices, x, params):
        """The interaction cost [K] of the joint samples: rows are the n_a trajectories [T, A K],
        choices [A, K] the pool index of each agent in each joint sample."""
        cfg = self.config
        T, K, A, n = cfg.horizon, cfg.num_samples, self.num_agents, self.agent_state_dim
        dtype = x.dtype
        if self.interaction_cost is None and self.interaction_terminal_cost is None:
            return jnp.zeros((K,), dtype)
        # A 1-D gather per state row and step (flat index a K + k_a), cheaper than take_along_axis on [A, K];
        # take_along_axis on [A, K]; rows the cost never reads are dropped with their stage-1 outputs.
        flat = (choices + K * jnp.arange(A, dtype=jnp.int32)[:, None]).reshape(A * K)

        def joint_at(step_rows):  # n x [A K] -> [A n, K], agent-major
            picked = [jnp.take(r, flat, mode="clip") for r in step_rows]
            # One stack of A n separate [K] rows: XLA cancels the cost's slices against it (as in the rollout),
            # so rows the cost never reads are not gathered; stacking [A, K] blocks materialised it twice.
            return jnp.stack([picked[i][a * K:(a + 1) * K] for a in range(A) for i in range(n)])

        total = jnp.zeros((K,), dtype)
        if self.interaction_cost is not None:
            ic = jax.vmap(self.interaction_cost, in_axes=(1, None, None))

            # One step at a time, like the stage-1 rollout (the whole [T, n, K] at once was slower).
            def body(acc, inputs):
                step_rows, t = inputs
                return acc + ic(joint_at(step_rows), t, params), None

            total, _ = jax.lax.scan(body, total, (rows, jnp.arange(T, dtype=jnp.int32)))
        if self.interaction_terminal_cost is not None:
            last = joint_at(tuple(r[-1] for r in rows))
            total = total + jax.vmap(self.interaction_terminal_cost, in_axes=(1, None))(last, params)
        return total

    # ------------------------------------------------------------------ the step
    def _plan_rollout(self, x, plan, params):
        f = self.dynamics

        def body(xt, u):
            nxt = f(xt, u, params)
            return nxt, nxt

        _, xs = jax.lax.scan(body, x, plan)
        return jnp.concatenate([x[None], xs], axis=0)

    def _step(self, state: ControllerState, x, params):
        u, next_state, info, samples, weights = mppi_step(self.config, state, x, params, self._simulate,
                                                          self._plan_rollout, self._sources, len(self.source_names))
        fixed = self.num_ancillary + 1
        # The average's own agent weights (XLA computes them once), zero on fallback as the weights are.
        agent_weights = jnp.where(info.fallback, 0.0, samples.agent_weights(weights))
        agent_shares = jnp.concatenate([agent_weights[:, :fixed], jnp.sum(agent_weights[:, fixed:], axis=1,
                                                                         keepdims=True)], axis=1)
        agent_controls, agent_states = samples.pools() if self.config.record_samples else (None, None)
        info = TwoStageInfo(
            *info, agent_costs=samples.own, agent_valid=samples.valid, survivors=samples.survivors,
            agent_fallback=samples.agent_fallback, choices=samples.choices.T, interaction_costs=samples.interaction,
            agent_shares=agent_shares, agent_controls=agent_controls, agent_states=agent_states,
        )
        return u, next_state, info

    def _simulate(self, key, plan, x, params) -> TwoStageSamples:
        """The sample and rollout stages: stage 1 (pools, every agent alone, discards) and stage 2 (the
        recombined joint samples and their joint costs)."""
        cfg = self.config
        K, J, A = cfg.num_samples, self.num_ancillary, self.num_agents
        n, m = self.agent_state_dim, self.agent_control_dim
        xa = x.reshape(A, n)
        self._check_model(xa[0], plan[0, :m], params)
        choice_key = step_key(key, jnp.asarray(-1, jnp.int32))
        fixed, noisy, open_ok = self._pools(key, plan, xa, params)
        own, fixed_seq, rows, flagged, fb_ok = self._stage1(xa, fixed, noisy, params)
        own = sanitize_costs(own)
        inputs_ok = jnp.ones((A, K), bool)
        if J:
            inputs_ok = inputs_ok.at[:, :J].set(ancillary_ok(open_ok, fb_ok, self._feedback_index))
        valid = inputs_ok & ~flagged & (own < self.discard_threshold)  # own < inf also drops +inf (and NaN)
        survivors = jnp.sum(valid, axis=1, dtype=jnp.int32)
        agent_fallback = survivors == 0
        pinned = agent_fallback[:, None] & (jnp.arange(K) == J)[None, :]  # [A, K]: the plan slice, pinned
        usable = valid | pinned
        charged = jnp.where(valid, own, jnp.where(pinned, jnp.where(jnp.isfinite(own), own, 0.0), jnp.inf))

        choices = self._choose(choice_key, usable)  # [A, K]
        # One planner at a time when batched (``plan_all``): with batch dimensions XLA fused the gathers into
        # the interaction cost and repeated them for every use of a row (docs/multiagent.md).
        interaction = sanitize_costs(jax.custom_batching.sequential_vmap(self._interaction)(rows, choices, x, params))
        costs = sanitize_costs(jnp.sum(jnp.take_along_axis(charged, choices, axis=1), axis=0) + interaction)
        return TwoStageSamples(costs=costs, fixed=fixed_seq, noisy=noisy, choices=choices, rows=rows, xa=xa, own=own,
                               valid=valid, survivors=survivors, agent_fallback=agent_fallback, interaction=interaction)

    # ------------------------------------------------------------------ eager fast path
    def _make_packing(self) -> Packing:
        cfg = self.config
        T, K, A = cfg.horizon, cfg.num_samples, self.num_agents
        n, m, P = self.agent_state_dim, self.agent_control_dim, len(self.source_names)
        shapes = {
            "costs": (K,), "control_costs": (K,), "weights": (K,), "eta": (), "temperature": (),
            "best_index": (), "sources": (K,), "shares": (P,), "plan": (T, A * m), "fallback": (),
            "agent_costs": (A, K), "agent_valid": (A, K), "survivors": (A,), "agent_fallback": (A,),
            "choices": (K, A), "interaction_costs": (K,), "agent_shares": (A, P),
        }
        if cfg.plan_states:
            shapes["planned_states"] = (T + 1, A * n)
        if cfg.record_samples:
            shapes.update(sampled_controls=(K, T, A * m), sampled_states=(K, T + 1, A * n),
                          agent_controls=(A, K, T, m), agent_states=(A, K, T + 1, n))
        return Packing(TwoStageInfo, shapes, integer=_INT_FIELDS, boolean=_BOOL_FIELDS)

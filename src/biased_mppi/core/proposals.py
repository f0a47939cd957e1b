"""Ancillary controllers: the proposals that bias the sampling distribution.

Each ancillary controller contributes exactly one of the K input sequences per control step (paper
Sec. III-B); the other K - J are Gaussian perturbations of the shifted previous plan. A controller
reads a proposal through one of two small protocols, never through its class:

* ``FeedbackProposal`` (``name``, ``policy``, ``init``): a closed-loop policy evaluated at every
  horizon step on the state of *its own* rollout, inside the same batched rollout as the Gaussian
  samples (LQR, energy-based swing-up, a tracker). It may carry internal state (an integrator, a
  dynamic H-infinity controller) that advances along its rollout: ``init`` is then not None.
* ``OpenLoopProposal`` (``name``, ``sequence``): a whole input sequence computed once from the current
  state (braking, go-slow, a sequence from a planner or a learned predictor).

A proposal serves either the joint problem (``Controller``; calls without an agent argument) or one
agent of a ``TwoStageController`` (calls with the agent index after t or x0); a per-agent one says so
with ``per_agent = True`` (absent: joint). Built-ins: ``FeedbackPolicy`` / ``OpenLoop`` (joint),
``AgentFeedbackPolicy`` / ``AgentOpenLoop`` (per agent), and the constants ``constant`` /
``agent_constant``. ``for_each_agent`` derives a per-agent proposal from a joint one built for one agent,
so that a controller written for the joint problem serves the two-stage one unchanged.

Shapes: x [n] one state, u [m] one input, sequence [T, m] (per agent: x_a [n_a], u_a [m_a], [T, m_a]).
``params`` is whatever the user passes to ``step`` (a pytree, or None).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, ClassVar, Protocol, runtime_checkable

import jax.numpy as jnp

__all__ = ["FeedbackProposal", "OpenLoopProposal", "Proposal", "FeedbackPolicy", "OpenLoop", "constant",
           "AgentFeedbackPolicy", "AgentOpenLoop", "agent_constant", "Ancillary", "AgentAncillary",
           "is_open_loop", "is_per_agent", "for_each_agent"]


@runtime_checkable
class FeedbackProposal(Protocol):
    """What a controller needs from a closed-loop ancillary controller.

    ``name``: a short identifier, unique among a controller's proposals (``source_names``).
    ``policy``: joint, ``policy(x, t, params) -> u`` (stateless) or ``policy(x, t, params, state) ->
    (u, state)`` (stateful); per agent, the same with ``agent`` after t. Traceable; u is clipped to
    the bounds before it is applied, and a non-finite u (or policy state) excludes the sample.
    ``init``: None (stateless) or ``init(x0, params) -> state`` (per agent ``init(x_a0, agent,
    params)``), called at every plan's start with the current state.
    """

    name: str
    policy: Callable[..., Any]
    init: Callable[..., Any] | None


@runtime_checkable
class OpenLoopProposal(Protocol):
    """What a controller needs from an open-loop ancillary controller.

    ``name``: as ``FeedbackProposal.name``.
    ``sequence``: joint, ``sequence(x0, params) -> [T, m]`` (or [m], held constant; a scalar when
    m = 1); per agent ``sequence(x_a0, agent, params) -> [T, m_a]`` (or [m_a]). Traceable, called once
    per step; a non-finite sequence excludes the sample.
    """

    name: str
    sequence: Callable[..., Any]


Proposal = FeedbackProposal | OpenLoopProposal


def is_open_loop(proposal) -> bool:
    """Whether a proposal is read as an ``OpenLoopProposal`` (it has a callable ``sequence``)."""
    return callable(getattr(proposal, "sequence", None))


def is_per_agent(proposal) -> bool:
    """Whether a proposal serves one agent of a ``TwoStageController`` (``per_agent``, default False)."""
    return bool(getattr(proposal, "per_agent", False))


@dataclasses.dataclass(frozen=True)
class _Feedback:
    """The fields of both closed-loop built-ins (``FeedbackPolicy``, ``AgentFeedbackPolicy``: their
    docstrings give the call signatures)."""

    policy: Callable[..., Any]
    name: str = "feedback"
    init: Callable[..., Any] | None = None

    @property
    def stateful(self) -> bool:
        return self.init is not None


# ---------------------------------------------------------------------------------------------- joint
@dataclasses.dataclass(frozen=True)
class FeedbackPolicy(_Feedback):
    """A closed-loop ancillary controller.

    Stateless: ``policy(x, t, params) -> u``.
    Stateful (``init`` given): ``policy(x, t, params, policy_state) -> (u, policy_state)`` and
    ``init(x0, params) -> policy_state``, called at the start of every rollout with the current state.

    x: [n] the state of this policy's own rollout at horizon step t (t: int32 scalar, 0..T-1).
    u: [m], clipped to the controller's bounds before it is applied.
    """

    per_agent: ClassVar[bool] = False


@dataclasses.dataclass(frozen=True)
class OpenLoop:
    """An open-loop ancillary controller: ``sequence(x0, params) -> [T, m]`` (or [m], held constant)."""

    sequence: Callable[[Any, Any], Any]
    name: str = "open_loop"
    per_agent: ClassVar[bool] = False


def constant(u, name: str = "constant") -> OpenLoop:
    """An open-loop primitive holding the input u ([m]) over the whole horizon (e.g. braking: zeros)."""
    u = jnp.asarray(u)

    def sequence(x0, params):
        del x0, params
        return u  # [m]: the controller broadcasts it to [T, m]

    return OpenLoop(sequence=sequence, name=name)


Ancillary = FeedbackPolicy | OpenLoop


# ---------------------------------------------------------------------------------------------- per agent
@dataclasses.dataclass(frozen=True)
class AgentFeedbackPolicy(_Feedback):
    """A closed-loop ancillary controller for one agent, evaluated on that agent's own rollout.

    Stateless: ``policy(x_a, t, agent, params) -> u_a``.
    Stateful (``init`` given): ``policy(x_a, t, agent, params, state) -> (u_a, state)`` and
    ``init(x_a0, agent, params) -> state``, called at every plan's start with the agent's state.

    x_a: [n_a] the agent's state at horizon step t (int32 [], 0..T-1); agent: int32 [], the agent served
    (index into the params' per-agent data, e.g. its goal); u_a: [m_a], clipped to the agent's bounds.
    """

    per_agent: ClassVar[bool] = True


@dataclasses.dataclass(frozen=True)
class AgentOpenLoop:
    """An open-loop ancillary controller for one agent: ``sequence(x_a0, agent, params) -> [T, m_a]``
    (or [m_a], held constant)."""

    sequence: Callable[[Any, Any, Any], Any]
    name: str = "open_loop"
    per_agent: ClassVar[bool] = True


def agent_constant(u, name: str = "constant") -> AgentOpenLoop:
    """Every agent holds the input u [m_a] over the whole horizon."""
    u = jnp.asarray(u)

    def sequence(x0, agent, params):
        del x0, agent, params
        return u

    return AgentOpenLoop(sequence=sequence, name=name)


AgentAncillary = AgentFeedbackPolicy | AgentOpenLoop


def for_each_agent(proposal, select: Callable[[Any, Any], Any] | None = None) -> AgentAncillary:
    """The per-agent proposal of a joint one built for a single agent (A = 1): agent a's call is
    ``proposal``'s on the agent's own state x_a with ``select(params, a)``, the params as that one-agent
    controller sees them (e.g. its goal alone, ``goals[a][None]``; default: ``params`` unchanged).

    Feedback (``FeedbackProposal``): ``policy(x_a, t, a, params[, state]) = proposal.policy(x_a, t,
    select(params, a)[, state])`` and ``init(x_a0, a, params) = proposal.init(x_a0, select(params, a))``;
    the policy state is the joint one's for one agent. Open loop (``OpenLoopProposal``):
    ``sequence(x_a0, a, params) = proposal.sequence(x_a0, select(params, a))``. The name is kept. A
    proposal that already serves one agent is refused (TypeError).
    """
    if is_per_agent(proposal):
        raise TypeError(f"{type(proposal).__name__} {getattr(proposal, 'name', '?')!r} already serves one agent; "
                        "for_each_agent derives a per-agent proposal from a joint one built for a single agent")
    select = select or (lambda params, agent: params)
    name = proposal.name
    if is_open_loop(proposal):
        def sequence(x0, agent, params):
            return proposal.sequence(x0, select(params, agent))

        return AgentOpenLoop(sequence=sequence, name=name)
    if proposal.init is None:
        def policy(x, t, agent, params):
            return proposal.policy(x, t, select(params, agent))

        return AgentFeedbackPolicy(policy=policy, name=name)

    def stateful_policy(x, t, agent, params, state):
        return proposal.policy(x, t, select(params, agent), state)

    def init(x0, agent, params):
        return proposal.init(x0, select(params, agent))

    return AgentFeedbackPolicy(policy=stateful_policy, name=name, init=init)

"""The ancillary controllers of the vessel experiments (paper Sec. V), for A vessels at once.

Every ancillary controller contributes one joint sample in which **every vessel** follows that
controller. Joint state x [A*6] and input [A*4] as in ``models.roboat``; ``vessel_ancillaries`` gives
the paper's four (go_slow, go_fast, braking, go_to_goal).

  go_slow:     constant f1 = f2 = GO_SLOW_THRUST = 1.5 N on the port/starboard surge thrusters,
               steady 0.5 m/s straight ahead.
  go_fast:     constant f1 = f2 = GO_FAST_THRUST = 6 N (full ahead), steady 2 m/s.
  braking:     zero velocity reference, tracked by the H-infinity controller (``ancillary.hinf``).
  go_to_goal:  at every horizon step, a velocity reference towards each vessel's goal in
               ``params`` (the ego vessel's true local goal, the others' estimated ones;
               ``goal_reference``):
                 v_world = V_GOAL (g - p) / max(||g - p||, SLOW_RADIUS)   (V_GOAL = 1.8 m/s; slows
                            down inside SLOW_RADIUS = 3 m, like the speed cost's reference),
                 [u_ref, v_ref] = R(psi)^T v_world,
                 r_ref = clip(K_HEADING * wrap(bearing(g - p) - psi), +-R_MAX)   (0 within 1 m;
                         K_HEADING = 1 /s, R_MAX = 0.5 rad/s),
               tracked by the H-infinity controller.
  track_prediction (the canal experiment's learned ancillary, paper Sec. V-B): follow the
               trajectory that a learned model predicted for each vessel at the plan's start
               (``PlannerParams.predicted`` [A, T + 1, 2], at the control rate, from
               ``predictors.trajectory``; ``prediction_reference``). At horizon step t, with q_t the
               predicted position:
                 v_world = (q_{t+1} - q_t) / DT + K_POSITION (q_{t+1} - p)   (feed-forward plus
                            position feedback, K_POSITION = 0.5 /s), at most V_MAX_TRACK = 2 m/s,
                 [u_ref, v_ref] = R(psi)^T v_world,
                 r_ref = clip(K_HEADING * wrap(bearing(q_{t+LEAD} - p) - psi), +-R_MAX)
                         (LEAD = 10 steps, 1 s; 0 when q_{t+LEAD} is within 0.5 m: the prediction
                         has stopped),
               tracked by the H-infinity controller.

Per-vessel versions for the two-stage planner (``core.multiagent``): ``agent_go_slow``,
``agent_go_fast``, ``agent_braking``, ``agent_go_to_goal``, ``agent_track_prediction`` (and
``agent_ancillaries``, the paper's four; ``agent_velocity_tracking``, any reference) are the joint
controllers built for one vessel and derived by ``core.proposals.for_each_agent``: they act on that
vessel's state s [6] alone, output its thrusts [4], and read their vessel's row of the params
(``params.goals[agent]``, ``params.predicted[agent]``); a tracker keeps one H-infinity state [1, nk]
(``HinfTracker.order``). Adding a vessel controller is its joint version; the per-vessel one is
``for_each_agent`` of it.

Every tracker-based controller (braking, go_to_goal, track_prediction and their per-vessel versions)
takes ``start`` (``hinf.STARTS``): "motion" (the default) starts each plan's tracker bumplessly, from
the state that holds the vessel's current velocity; "rest" from zero, as if the vessel were at rest
(``hinf.start_state``).

Rationale (how the paper's descriptions were read): docs/vessels.md.
"""

from __future__ import annotations

from collections.abc import Callable

import jax.numpy as jnp
import numpy as np

from biased_mppi import numerics
from biased_mppi.ancillary.hinf import STARTS, HinfTracker, velocity_tracking_policy
from biased_mppi.core.proposals import (AgentFeedbackPolicy, AgentOpenLoop, FeedbackPolicy, OpenLoop, constant,
                                        for_each_agent)
from biased_mppi.models import roboat

__all__ = ["go_slow", "go_fast", "braking", "go_to_goal", "goal_reference", "vessel_ancillaries", "track_prediction",
           "prediction_reference", "GO_SLOW_THRUST", "GO_FAST_THRUST", "V_GOAL", "K_HEADING", "R_MAX", "SLOW_RADIUS",
           "K_POSITION", "LEAD", "V_MAX_TRACK", "agent_go_slow", "agent_go_fast", "agent_braking", "agent_go_to_goal",
           "agent_track_prediction", "agent_ancillaries", "agent_velocity_tracking"]

GO_SLOW_THRUST = 1.5  # N per surge thruster
GO_FAST_THRUST = 6.0  # N per surge thruster
V_GOAL = 1.8  # m/s, go-to-goal speed
K_HEADING = 1.0  # 1/s, yaw-rate reference per radian of bearing error
R_MAX = 0.5  # rad/s
SLOW_RADIUS = 3.0  # m
K_POSITION = 0.5  # 1/s, position feedback of the prediction tracker
LEAD = 10  # steps (1 s): the tracker aims its heading at the predicted point this far ahead
V_MAX_TRACK = 2.0  # m/s


def _surge(num_agents: int, thrust: float) -> np.ndarray:
    return np.tile([thrust, thrust, 0.0, 0.0], int(num_agents)).astype(np.float32)


def go_slow(num_agents: int, thrust: float = GO_SLOW_THRUST) -> OpenLoop:
    """Every vessel: constant small forward thrust."""
    return constant(jnp.asarray(_surge(num_agents, thrust)), name="go_slow")


def go_fast(num_agents: int, thrust: float = GO_FAST_THRUST) -> OpenLoop:
    """Every vessel: constant large forward thrust."""
    return constant(jnp.asarray(_surge(num_agents, thrust)), name="go_fast")


def braking(num_agents: int, start: str = STARTS[0]) -> FeedbackPolicy:
    """Every vessel: track nu_ref = 0 with the H-infinity controller (started as ``start`` says)."""
    count = int(num_agents)

    def reference(x, t, params):
        del t, params
        return jnp.zeros((count, 3), x.dtype)

    return velocity_tracking_policy(reference, count, "braking", start=start)


def goal_reference(x, goals, speed: float = V_GOAL, k_heading: float = K_HEADING, r_max: float = R_MAX,
                   slow_radius: float = SLOW_RADIUS):
    """The go-to-goal velocity reference [A, 3] for the joint state x [A*6] and goals [A, 2]."""
    s = x.reshape(-1, roboat.STATE_DIM)
    delta = goals - s[:, :2]
    dist = jnp.sqrt(jnp.sum(delta**2, axis=1))
    v_world = speed * delta / jnp.maximum(dist, slow_radius)[:, None]
    psi = s[:, 2]
    c, sn = numerics.cos(psi), numerics.sin(psi)
    u_ref = c * v_world[:, 0] + sn * v_world[:, 1]
    v_ref = -sn * v_world[:, 0] + c * v_world[:, 1]
    bearing_error = numerics.wrap_angle(jnp.arctan2(delta[:, 1], delta[:, 0]) - psi)
    r_ref = jnp.where(dist > 1.0, jnp.clip(k_heading * bearing_error, -r_max, r_max), 0.0)
    return jnp.stack([u_ref, v_ref, r_ref], axis=1)


def go_to_goal(num_agents: int, goals_of: Callable | None = None, start: str = STARTS[0],
               slow_radius: float = SLOW_RADIUS) -> FeedbackPolicy:
    """Every vessel: towards its goal, re-aimed at every horizon step, slowing down inside ``slow_radius``.
    ``goals_of(params) -> [A, 2]`` (default ``params.goals``); the tracker starts as ``start`` says."""
    goals_of = goals_of or (lambda params: params.goals)

    def reference(x, t, params):
        del t
        return goal_reference(x, jnp.asarray(goals_of(params), x.dtype), slow_radius=slow_radius)

    return velocity_tracking_policy(reference, int(num_agents), "go_to_goal", start=start)


def vessel_ancillaries(num_agents: int, goals_of: Callable | None = None, start: str = STARTS[0]) -> tuple:
    """The paper's four: (go_slow, go_fast, braking, go_to_goal), the trackers started as ``start`` says."""
    return (go_slow(num_agents), go_fast(num_agents), braking(num_agents, start),
            go_to_goal(num_agents, goals_of, start))


def prediction_reference(x, t, predicted, k_position: float = K_POSITION, lead: int = LEAD,
                         k_heading: float = K_HEADING, r_max: float = R_MAX):
    """The velocity reference [A, 3] at horizon step t (int32) that follows ``predicted`` [A, T + 1, 2]
    (world positions at the control rate, row 0 at the plan's start) from the joint state x [A*6]."""
    s = x.reshape(-1, roboat.STATE_DIM)
    last = predicted.shape[1] - 1
    q_now = predicted[:, jnp.minimum(t, last)]
    q_next = predicted[:, jnp.minimum(t + 1, last)]
    q_lead = predicted[:, jnp.minimum(t + lead, last)]
    v_world = (q_next - q_now) / roboat.DT + k_position * (q_next - s[:, :2])
    speed = jnp.sqrt(jnp.sum(v_world**2, axis=1, keepdims=True))
    v_world = v_world * jnp.minimum(1.0, V_MAX_TRACK / jnp.maximum(speed, 1e-9))
    psi = s[:, 2]
    c, sn = numerics.cos(psi), numerics.sin(psi)
    u_ref = c * v_world[:, 0] + sn * v_world[:, 1]
    v_ref = -sn * v_world[:, 0] + c * v_world[:, 1]
    delta = q_lead - s[:, :2]
    bearing_error = numerics.wrap_angle(jnp.arctan2(delta[:, 1], delta[:, 0]) - psi)
    far = jnp.sum(delta**2, axis=1) > 0.25
    r_ref = jnp.where(far, jnp.clip(k_heading * bearing_error, -r_max, r_max), 0.0)
    return jnp.stack([u_ref, v_ref, r_ref], axis=1)


def track_prediction(num_agents: int, predicted_of: Callable | None = None, start: str = STARTS[0]) -> FeedbackPolicy:
    """Every vessel: track its learned predicted trajectory with the H-infinity controller (started as
    ``start`` says). ``predicted_of(params) -> [A, T + 1, 2]`` (default ``params.predicted``)."""
    predicted_of = predicted_of or (lambda params: params.predicted)

    def reference(x, t, params):
        return prediction_reference(x, t, jnp.asarray(predicted_of(params), x.dtype))

    return velocity_tracking_policy(reference, int(num_agents), "learned", start=start)


# ------------------------------------------------------------------ per vessel (two-stage planner)
# Each is the joint controller for one vessel (``core.proposals.for_each_agent``), fed its vessel's row of
# the params.
def agent_go_slow(thrust: float = GO_SLOW_THRUST) -> AgentOpenLoop:
    """One vessel: constant small forward thrust (``go_slow`` for one vessel)."""
    return for_each_agent(go_slow(1, thrust))


def agent_go_fast(thrust: float = GO_FAST_THRUST) -> AgentOpenLoop:
    """One vessel: constant large forward thrust (``go_fast`` for one vessel)."""
    return for_each_agent(go_fast(1, thrust))


def agent_velocity_tracking(reference: Callable, name: str, tracker: HinfTracker | None = None,
                            start: str = STARTS[0]) -> AgentFeedbackPolicy:
    """One vessel tracking ``reference(s [6], t, agent, params) -> nu_ref [3]`` with its own H-infinity
    controller (``hinf.velocity_tracking_policy`` for one vessel: state [1, nk], set at the plan's start as
    ``start`` says); returns thrusts [4]."""

    def one_vessel(x, t, selected):
        agent, params = selected
        return jnp.asarray(reference(x, t, agent, params))[None]

    joint = velocity_tracking_policy(one_vessel, 1, name, tracker=tracker, start=start)
    return for_each_agent(joint, lambda params, agent: (agent, params))


def agent_braking(start: str = STARTS[0]) -> AgentFeedbackPolicy:
    """One vessel: track nu_ref = 0 (``braking`` for one vessel; the tracker started as ``start`` says)."""
    return for_each_agent(braking(1, start))


def agent_go_to_goal(goals_of: Callable | None = None, start: str = STARTS[0],
                     slow_radius: float = SLOW_RADIUS) -> AgentFeedbackPolicy:
    """One vessel: towards its goal ``goals_of(params)[agent]`` (default ``params.goals``), re-aimed at every
    horizon step, slowing down inside ``slow_radius`` (``go_to_goal`` for one vessel); the tracker starts as
    ``start`` says."""
    goals_of = goals_of or (lambda params: params.goals)
    joint = go_to_goal(1, goals_of=lambda goal: goal, start=start, slow_radius=slow_radius)
    return for_each_agent(joint, lambda params, agent: jnp.asarray(goals_of(params))[agent][None])


def agent_track_prediction(predicted_of: Callable | None = None, start: str = STARTS[0]) -> AgentFeedbackPolicy:
    """One vessel: track its learned predicted trajectory ``predicted_of(params)[agent]`` [T + 1, 2]
    (default ``params.predicted``; ``track_prediction`` for one vessel); the tracker starts as ``start``
    says."""
    predicted_of = predicted_of or (lambda params: params.predicted)
    joint = track_prediction(1, predicted_of=lambda predicted: predicted, start=start)
    return for_each_agent(joint, lambda params, agent: jnp.asarray(predicted_of(params))[agent][None])


def agent_ancillaries(goals_of: Callable | None = None, start: str = STARTS[0]) -> tuple:
    """The paper's four for one vessel each: (go_slow, go_fast, braking, go_to_goal), the trackers started
    as ``start`` says."""
    return (agent_go_slow(), agent_go_fast(), agent_braking(start), agent_go_to_goal(goals_of, start))

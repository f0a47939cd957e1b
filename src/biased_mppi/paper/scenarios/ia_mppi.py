"""Interaction-aware MPPI (IA-MPPI, Streichenberg et al. 2023) for A vessels, as used in the paper's
Sec. V: the cost terms, the goal estimation and the decentralised planner.

Decentralised and communication-free: every vessel runs its own planner over the **joint** state
x [A*6] of all vessels (``models.roboat``, vessel-major), plans inputs [T, A*4] for all of them, and
applies only its own first input. What it knows of the others is their observed pose and velocity;
their goals are estimated with constant velocity (``estimate_goals``). All planners are one
``Controller`` evaluated with different ``PlannerParams`` (``plan_all`` vmaps over the ego vessel).

Sampling schemes (``make_controller(..., sampling=...)``):
  "joint" (default): a **single joint stage**: the K samples are joint input sequences [T, A*4]
    (Gaussian around the previous joint plan, Sigma_s per vessel, plus one joint sample per ancillary
    controller), rolled out jointly and charged with the full joint cost below (a ``Controller``).
  "two-stage": the IA-MPPI paper's two stages (``core.multiagent.TwoStageController``): every vessel's
    K samples rolled out alone and charged the per-vessel terms (``VESSEL_TERMS``, ``vessel_cost``);
    a vessel's sample is discarded when its obstacle (land) term fires, i.e. obstacle(p) >= 1 (its
    weighted cost reaches the obstacle weight) at some step (``land_discard``); K joint samples are
    recombined from the survivors and charged the interaction terms (``INTERACTION_TERMS``,
    ``interaction_cost``). Ancillary controllers are the per-vessel ones (``ancillary.vessels.
    agent_ancillaries``). The joint cost of a sample is the same sum of terms in both schemes.

Cost (``running_cost``) on every predicted joint state, a sum of named, weighted terms
(``CostWeights``; unweighted values from ``cost_terms``). Per vessel i (position p, heading psi,
body velocity (u, v), yaw rate r, goal g from ``PlannerParams.goals``, d = ||p - g||):
  goal       d
  backward   relu(-u)
  velocity   u^2 + v^2
  yaw_rate   r^2
  speed      (u - v_ref)^2,  v_ref = V_CRUISE min(1, d / SLOW_RADIUS)  (V_CRUISE = 1.8 m/s, 3 m)
  overspeed  relu(u - v_ref)^2: only speed above the reference, so that waiting (u = 0) costs no more
             than circling (the "waiting" variant's speed term in place of ``speed``)
  sway       v^2
  heading    2 (1 - cos(bearing(g - p) - psi)) if d > heading_deadband (= wrap(.)^2 to second order,
             bounded, no atan2 in the rollout)
Between vessels (p_ij = p_j - p_i, all with the geometry in ``RuleGeometry``):
  collision  [||p_ij|| < collision_radius], each unordered pair
  contact    [the hulls touch], each unordered pair: every LENGTH x WIDTH hull covered by two circles
             (centres +-LENGTH/4 along the heading, radius CONTACT_RADIUS, the smallest such cover,
             which lies within CONTACT_RADIUS - WIDTH/2 = 0.093 m of the hull), and a pair touches when
             two of its circles overlap: it never misses a contact and flags none whose hulls are
             0.19 m apart or more; the collision term then serves as a soft margin
  head_on    ordered pairs (i, j): j within head_on_range in i's right-side cone (within cone of
             i's starboard beam), headings opposite within cone, both moving (> moving_speed)
             -> keep right: pass port to port
  give_way   ordered pairs with priority[i, j] = 1 (j has the right of way over i, decided at the
             plan's start by ``right_of_way``): i crosses j's path ahead of j. In the frame of j's
             course at the plan's start (PlannerParams.course), centred on j's predicted position:
             i is ahead (0 < along < give_way_ahead) and on the other side of j's path than it was
             at the plan's start (lateral sign flipped). Waiting on its own side, or passing
             behind j, costs nothing.
  stand_on   wrap(psi_j - course_j)^2 for every j with the right of way over someone: the stand-on
             vessel keeps its course
  obstacle   sum_i obstacle(p_i) for a user hook ``obstacle(p [2]) -> cost`` (None: open water)
Weights and ranges by name (``COST_VARIANTS``): "ours" (the defaults of ``CostWeights`` and
``RuleGeometry``) and "authors" (the PyTorch re-implementation's).

Right of way (``right_of_way``, at the plan's start, from the observed joint state): j has priority
over i if ||p_ij|| < row_range, j is in front-right of i (in i's body frame x > 0, y < 0), they
cross roughly perpendicular (j heads within cone of i's port side: |wrap(psi_j - psi_i - pi/2)| <
cone) and j moves (> moving_speed). Closed loops hold the flag (``hold_right_of_way``) until j has
crossed i's course line.

Goal estimation (``estimate_goals``): the ego vessel uses its true local goal; any other j is
expected at g_j = p_j + v_j T DT (world velocity, constant over the horizon), clipped to within
``RuleGeometry.goal_clip`` of p_j. A vessel at rest is expected to stay where it is. With a map
(``free``), an estimate inside land (or too close to it) is stepped back along the line from p_j to
the first free point (``step_back``), as the IA-MPPI paper does.

Why these terms, weights and ranges, and what they measured: ``docs/vessels.md``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi import numerics
from biased_mppi.core import Controller, EtaBand, MPPIConfig, TwoStageController
from biased_mppi.core.proposals import is_per_agent
from biased_mppi.models import roboat

__all__ = [
    "CostWeights", "RuleGeometry", "PlannerParams", "TERMS", "split", "estimate_goals", "right_of_way",
    "head_on_flags", "hold_right_of_way", "cost_terms", "running_cost", "noise_cov", "make_controller", "planner_params", "plan_all",
    "V_CRUISE", "SLOW_RADIUS", "VESSEL_TERMS", "INTERACTION_TERMS", "vessel_terms", "interaction_terms", "vessel_cost",
    "interaction_cost", "land_discard", "SAMPLING", "step_back", "hulls_touch", "CONTACT_RADIUS",
]

V_CRUISE = 1.8  # m/s
SLOW_RADIUS = 3.0  # m, the speed reference ramps down to 0 inside it
TERMS = ("goal", "backward", "velocity", "yaw_rate", "speed", "sway", "heading", "collision", "head_on", "give_way",
         "stand_on", "obstacle", "overspeed", "contact")
VESSEL_TERMS = ("goal", "backward", "velocity", "yaw_rate", "speed", "sway", "heading", "obstacle",
                "overspeed")  # one vessel's own
INTERACTION_TERMS = ("collision", "head_on", "give_way", "stand_on", "contact")  # between vessels (the rules)
CONTACT_RADIUS = float(np.hypot(roboat.LENGTH / 4, roboat.WIDTH / 2))  # m, the hull's two-circle cover


class CostWeights(NamedTuple):
    """Weight of each named term (module docstring)."""

    goal: float = 2.0
    backward: float = 1.0
    velocity: float = 0.05
    yaw_rate: float = 0.01
    speed: float = 5.0
    sway: float = 2.0
    heading: float = 1.0
    collision: float = 1000.0
    head_on: float = 100.0
    give_way: float = 100.0
    stand_on: float = 5.0
    obstacle: float = 1000.0
    overspeed: float = 0.0
    contact: float = 0.0


class RuleGeometry(NamedTuple):
    """Distances [m], speeds [m/s] and angles [rad] of the interaction terms and goal estimation."""

    collision_radius: float = 1.5  # centre distance charged as a collision (hulls touch below ~1.0 m)
    head_on_range: float = 4.0
    row_range: float = 10.0
    give_way_ahead: float = 6.0
    moving_speed: float = 0.05
    cone: float = float(np.pi / 4)
    goal_clip: float = 10.0
    heading_deadband: float = 0.5
    slow_radius: float = 3.0  # the speed reference (and Go-to-Goal's) ramps down to 0 inside it


class PlannerParams(NamedTuple):
    """What one vessel's planner knows at the plan's start (``Controller.step``'s params).

    goals: [A, 2] the ego's true local goal and the others' estimated goals.
    priority: [A, A] 1.0 where j has the right of way over i (row i, column j), else 0.
    course: [A] every vessel's heading at the plan's start.
    positions: [A, 2] every vessel's position at the plan's start.
    ego: [] int32, the planning vessel.
    predicted: [A, T + 1, 2] every vessel's trajectory as predicted at the plan's start by a learned
      model (row 0: the current positions), for the learned ancillary (``ancillary.vessels.
      track_prediction``); None without one.
    """

    goals: jax.Array
    priority: jax.Array
    course: jax.Array
    positions: jax.Array
    ego: jax.Array
    predicted: jax.Array | None = None


class _Vessel(NamedTuple):
    x: jax.Array
    y: jax.Array
    psi: jax.Array
    u: jax.Array
    v: jax.Array
    r: jax.Array
    cos: jax.Array
    sin: jax.Array


def split(x, num_agents: int) -> list[_Vessel]:
    """The joint state [A*6] as A vessels (with cos/sin of the heading)."""
    out = []
    for a in range(int(num_agents)):
        s = x[roboat.STATE_DIM * a: roboat.STATE_DIM * (a + 1)]
        out.append(_Vessel(s[0], s[1], s[2], s[3], s[4], s[5], numerics.cos(s[2]), numerics.sin(s[2])))
    return out


def _world_velocity(s: _Vessel):
    return s.u * s.cos - s.v * s.sin, s.u * s.sin + s.v * s.cos


STEP_BACK_POINTS = 32  # candidate points on the line p_j -> g_j for the goal step-back


def step_back(position, goal, free: Callable, points: int = STEP_BACK_POINTS):
    """The goal [2] stepped back along the line from ``position`` [2] to the first free point
    (``free(p [2]) -> bool``): ``goal`` itself when free, else the free candidate of
    position + s (goal - position), s = (points - 1 .. 0) / (points - 1), nearest the goal; the
    position when none is free."""
    s = jnp.linspace(1.0, 0.0, points, dtype=goal.dtype)[:, None]
    candidates = position[None] + s * (goal - position)[None]
    ok = jax.vmap(free)(candidates)
    first = jnp.argmax(ok)
    return jnp.where(jnp.any(ok), candidates[first], position)


def estimate_goals(x, true_goals, ego, horizon: int, dt: float = roboat.DT, clip: float = 3.0,
                   free: Callable | None = None):
    """[A, 2]: the ego's true goal (true_goals [A, 2]), constant-velocity goals for the others from
    the joint state x [A*6]: p_j + v_j horizon dt, at most ``clip`` metres from p_j; with ``free``
    (``p [2] -> bool``, e.g. off land), an estimate that is not free is stepped back along the line
    to the first free point (``step_back``; the IA-MPPI paper's rule)."""
    s = jnp.asarray(x).reshape(-1, roboat.STATE_DIM)
    c, sn = jnp.cos(s[:, 2]), jnp.sin(s[:, 2])
    vel = jnp.stack([s[:, 3] * c - s[:, 4] * sn, s[:, 3] * sn + s[:, 4] * c], axis=1)
    step = vel * (horizon * dt)
    length = jnp.sqrt(jnp.sum(step**2, axis=1, keepdims=True))
    step = step * jnp.minimum(1.0, clip / jnp.maximum(length, 1e-9))
    estimated = s[:, :2] + step
    if free is not None:
        estimated = jax.vmap(lambda p, g: step_back(p, g, free))(s[:, :2], estimated)
    is_ego = jnp.arange(s.shape[0]) == ego
    return jnp.where(is_ego[:, None], jnp.asarray(true_goals, estimated.dtype), estimated)


def right_of_way(x, geometry: RuleGeometry = RuleGeometry()):
    """[A, A]: 1.0 where j has the right of way over i (module docstring), from the joint state [A*6]."""
    s = jnp.asarray(x).reshape(-1, roboat.STATE_DIM)
    a = s.shape[0]
    c, sn = jnp.cos(s[:, 2]), jnp.sin(s[:, 2])
    dx = s[None, :, 0] - s[:, None, 0]  # [i, j]: p_j - p_i
    dy = s[None, :, 1] - s[:, None, 1]
    fwd = c[:, None] * dx + sn[:, None] * dy  # in i's body frame
    left = -sn[:, None] * dx + c[:, None] * dy
    dist = jnp.sqrt(dx**2 + dy**2)
    # j heads towards i's port side: cos(psi_j - psi_i - pi/2) = sin(psi_j - psi_i) > cos(cone)
    crossing = (sn[None, :] * c[:, None] - c[None, :] * sn[:, None]) > np.cos(geometry.cone)
    moving = jnp.sqrt(s[:, 3] ** 2 + s[:, 4] ** 2) > geometry.moving_speed
    flags = (dist < geometry.row_range) & (fwd > 0) & (left < 0) & crossing & moving[None, :]
    return jnp.where(jnp.eye(a, dtype=bool), 0.0, flags.astype(s.dtype))


def hulls_touch(si: _Vessel, sj: _Vessel):
    """Whether the hulls of i and j may touch: some circle of i's two-circle cover overlaps one of j's
    (``contact`` in the module docstring)."""
    q = roboat.LENGTH / 4
    ci = [(si.x + k * q * si.cos, si.y + k * q * si.sin) for k in (-1.0, 1.0)]
    cj = [(sj.x + k * q * sj.cos, sj.y + k * q * sj.sin) for k in (-1.0, 1.0)]
    d2 = [(xi - xj) ** 2 + (yi - yj) ** 2 for xi, yi in ci for xj, yj in cj]
    nearest = functools.reduce(jnp.minimum, d2)
    return nearest < (2.0 * CONTACT_RADIUS) ** 2


def head_on_flags(si: _Vessel, sj: _Vessel, geometry: RuleGeometry = RuleGeometry()):
    """The head-on rule's condition for (i, j): j on i's starboard side in a head-on encounter."""
    dx, dy = sj.x - si.x, sj.y - si.y
    dist2 = dx**2 + dy**2
    starboard = si.sin * dx - si.cos * dy  # component of p_ij along i's starboard beam (-y body)
    cone = np.cos(geometry.cone)
    in_cone = (starboard > 0) & (starboard**2 > cone**2 * dist2)
    opposite = (si.cos * sj.cos + si.sin * sj.sin) < -cone
    vi2, vj2 = si.u**2 + si.v**2, sj.u**2 + sj.v**2
    moving = (vi2 > geometry.moving_speed**2) & (vj2 > geometry.moving_speed**2)
    return in_cone & opposite & moving & (dist2 < geometry.head_on_range**2)


def vessel_terms(s: _Vessel, goal, geometry: RuleGeometry = RuleGeometry(), obstacle: Callable | None = None) -> dict:
    """The unweighted per-vessel terms (``VESSEL_TERMS``) of one vessel s with goal [2]."""
    gx, gy = goal[0] - s.x, goal[1] - s.y
    dist = jnp.sqrt(gx**2 + gy**2 + 1e-12)
    v_ref = V_CRUISE * jnp.minimum(1.0, dist / geometry.slow_radius)
    cos_err = (s.cos * gx + s.sin * gy) / dist
    return {
        "goal": dist,
        "backward": jnp.maximum(-s.u, 0.0),
        "velocity": s.u**2 + s.v**2,
        "yaw_rate": s.r**2,
        "speed": (s.u - v_ref) ** 2,
        "sway": s.v**2,
        "heading": jnp.where(dist > geometry.heading_deadband, 2.0 * (1.0 - cos_err), 0.0),
        "obstacle": jnp.zeros_like(dist) if obstacle is None else obstacle(jnp.stack([s.x, s.y])),
        "overspeed": jnp.maximum(s.u - v_ref, 0.0) ** 2,
    }


def interaction_terms(vessels: list[_Vessel], params: PlannerParams, geometry: RuleGeometry = RuleGeometry()) -> dict:
    """The unweighted interaction terms (``INTERACTION_TERMS``) of the vessels (``split``), summed over pairs."""
    dtype = vessels[0].x.dtype
    t = {name: jnp.zeros((), dtype) for name in INTERACTION_TERMS}
    course_cos, course_sin = jnp.cos(params.course), jnp.sin(params.course)
    rel0 = params.positions[:, None, :] - params.positions[None, :, :]  # [i, j]: p_i - p_j at the start
    lateral0 = -course_sin[None, :] * rel0[..., 0] + course_cos[None, :] * rel0[..., 1]
    for i, si in enumerate(vessels):
        for j, sj in enumerate(vessels):
            if i == j:
                continue
            if i < j:
                d2 = (sj.x - si.x) ** 2 + (sj.y - si.y) ** 2
                t["collision"] = t["collision"] + (d2 < geometry.collision_radius**2).astype(dtype)
                t["contact"] = t["contact"] + hulls_touch(si, sj).astype(dtype)
            t["head_on"] = t["head_on"] + head_on_flags(si, sj, geometry).astype(dtype)
            # i crosses j's path ahead of j (j's course at the plan's start)
            dx, dy = si.x - sj.x, si.y - sj.y
            along = course_cos[j] * dx + course_sin[j] * dy
            lateral = -course_sin[j] * dx + course_cos[j] * dy
            side0 = lateral0[i, j]
            crossed = (along > 0) & (along < geometry.give_way_ahead) & (lateral * side0 < 0)
            t["give_way"] = t["give_way"] + params.priority[i, j] * crossed.astype(dtype)
    stand_on = jnp.max(params.priority, axis=0)  # [A]: j has the right of way over someone
    for j, sj in enumerate(vessels):
        t["stand_on"] = t["stand_on"] + stand_on[j] * numerics.wrap_angle(sj.psi - params.course[j]) ** 2
    return t


def cost_terms(x, params: PlannerParams, num_agents: int, geometry: RuleGeometry = RuleGeometry(),
               obstacle: Callable | None = None) -> dict:
    """The unweighted terms (``TERMS``) on one joint state x [A*6], summed over vessels / pairs."""
    vessels = split(x, num_agents)
    t = {name: jnp.zeros((), x.dtype) for name in VESSEL_TERMS}
    for i, s in enumerate(vessels):
        for name, value in vessel_terms(s, params.goals[i], geometry, obstacle).items():
            t[name] = t[name] + value
    t.update(interaction_terms(vessels, params, geometry))
    return {name: t[name] for name in TERMS}


def running_cost(num_agents: int, weights: CostWeights = CostWeights(), geometry: RuleGeometry = RuleGeometry(),
                 obstacle: Callable | None = None):
    """``c(x_next [A*6], u [A*4], t, params: PlannerParams) -> []``: the weighted sum of the terms."""
    w = weights._asdict()

    def cost(x, u, t, params):
        del u, t
        terms = cost_terms(x, params, num_agents, geometry, obstacle)
        return sum(w[name] * value for name, value in terms.items() if w[name] != 0.0)

    return cost


def vessel_cost(weights: CostWeights = CostWeights(), geometry: RuleGeometry = RuleGeometry(),
                obstacle: Callable | None = None):
    """The two-stage planner's per-vessel cost ``c(s_next [6], f [4], t, agent, params) -> []``: the weighted
    ``VESSEL_TERMS`` of vessel ``agent`` (its goal: ``params.goals[agent]``)."""
    w = weights._asdict()

    def cost(s, f, t, agent, params):
        del f, t
        terms = vessel_terms(split(s, 1)[0], params.goals[agent], geometry, obstacle)
        return sum(w[name] * value for name, value in terms.items() if w[name] != 0.0)

    return cost


def interaction_cost(num_agents: int, weights: CostWeights = CostWeights(), geometry: RuleGeometry = RuleGeometry()):
    """The two-stage planner's interaction cost ``c(x_next [A*6], t, params) -> []``: the weighted
    ``INTERACTION_TERMS``."""
    w = weights._asdict()

    def cost(x, t, params):
        del t
        terms = interaction_terms(split(x, num_agents), params, geometry)
        return sum(w[name] * value for name, value in terms.items() if w[name] != 0.0)

    return cost


def land_discard(obstacle: Callable):
    """``d(s_next [6], f [4], t, agent, params) -> bool``: the vessel's obstacle (land) term fires,
    obstacle(p) >= 1, i.e. its weighted cost reaches the obstacle weight (the canal's term is an
    indicator, so: within the wall clearance of land)."""

    def discard(s, f, t, agent, params):
        del f, t, agent, params
        return obstacle(s[:2]) >= 1.0

    return discard


def noise_cov(num_agents: int, per_vessel=(6.0, 6.0, 0.12, 0.12)) -> np.ndarray:
    """Sigma_s [A*4] diagonal: the paper's diag(6, 6, 0.12, 0.12) for every vessel."""
    return np.tile(np.asarray(per_vessel, np.float64), int(num_agents))


SAMPLING = ("joint", "two-stage")


def make_controller(num_agents: int, num_samples: int, ancillary=(), horizon: int = 100,
                    eta=(5.0, 10.0), temperature: float = 0.1, weights: CostWeights = CostWeights(),
                    geometry: RuleGeometry = RuleGeometry(), obstacle: Callable | None = None,
                    model: roboat.RoboatParams = roboat.WITHOUT_CORIOLIS, sampling: str = "joint",
                    **overrides) -> Controller | TwoStageController:
    """One IA-MPPI planner over the joint state of ``num_agents`` vessels (paper weighting, eta band);
    ``model``: the vessel parameters of the planner's model (see ``models.roboat`` on Coriolis).

    ``sampling``: "joint" (a ``Controller``; ``ancillary``: joint proposals, ``ancillary.vessels.
    vessel_ancillaries``) or "two-stage" (a ``TwoStageController``; ``ancillary``: per-vessel proposals,
    ``ancillary.vessels.agent_ancillaries``; samples on land discarded by ``land_discard``). Both have
    ``init`` / ``step`` and work with ``plan_all``."""
    if sampling not in SAMPLING:
        raise ValueError(f"sampling must be one of {SAMPLING}, got {sampling!r}")
    lo, hi = roboat.joint_bounds(num_agents)
    cfg = MPPIConfig(
        horizon=horizon, num_samples=num_samples, state_dim=roboat.STATE_DIM * num_agents,
        control_dim=roboat.INPUT_DIM * num_agents, noise_cov=noise_cov(num_agents), lower=lo, upper=hi,
        temperature=temperature, temperature_rule=EtaBand(*eta), **overrides,
    )
    if sampling == "joint":
        cost = running_cost(num_agents, weights, geometry, obstacle)
        return Controller(cfg, roboat.joint_dynamics(num_agents, model), cost, ancillary=tuple(ancillary))
    joint = [a.name for a in ancillary if not is_per_agent(a)]
    if joint:
        raise TypeError(f"sampling='two-stage' needs per-vessel ancillary controllers (ancillary.vessels."
                        f"agent_ancillaries()), got the joint ones {joint}")

    def dynamics(s, f, params=None):
        del params
        return roboat.step(s, f, model)

    return TwoStageController(
        cfg, num_agents, dynamics, vessel_cost(weights, geometry, obstacle),
        interaction_cost=interaction_cost(num_agents, weights, geometry),
        discard=None if obstacle is None or weights.obstacle == 0.0 else land_discard(obstacle),
        ancillary=tuple(ancillary),
    )


def hold_right_of_way(held, x, geometry: RuleGeometry = RuleGeometry()):
    """[A, A]: the right of way, kept once established. ``held`` [A, A] is the previous step's
    (zeros at the start). A held flag (i gives way to j) stays until j is no longer on i's starboard
    side (it has crossed i's course line) or is out of range; ``right_of_way`` can set it anew.
    Each vessel can keep this from its own observations: still communication-free (why it is held:
    ``docs/vessels.md``)."""
    s = jnp.asarray(x).reshape(-1, roboat.STATE_DIM)
    c, sn = jnp.cos(s[:, 2]), jnp.sin(s[:, 2])
    dx = s[None, :, 0] - s[:, None, 0]
    dy = s[None, :, 1] - s[:, None, 1]
    left = -sn[:, None] * dx + c[:, None] * dy  # j in i's body frame
    near = dx**2 + dy**2 < geometry.row_range**2
    keep = jnp.asarray(held, s.dtype) * ((left < 0) & near).astype(s.dtype)
    return jnp.maximum(keep, right_of_way(x, geometry))


def planner_params(x, true_goals, ego, horizon: int, geometry: RuleGeometry = RuleGeometry(),
                   priority=None, predicted=None, free: Callable | None = None) -> PlannerParams:
    """The params of vessel ``ego``'s planner at the plan's start, from the observed joint state x
    (``priority``: the right-of-way flags to use, default ``right_of_way(x)``; ``predicted``: the
    learned model's predictions [A, T + 1, 2], if any; ``free``: the goal step-back's test, as in
    ``estimate_goals``)."""
    s = jnp.asarray(x).reshape(-1, roboat.STATE_DIM)
    return PlannerParams(
        goals=estimate_goals(x, true_goals, ego, horizon, clip=geometry.goal_clip, free=free),
        priority=right_of_way(x, geometry) if priority is None else jnp.asarray(priority, s.dtype),
        course=s[:, 2], positions=s[:, :2], ego=jnp.asarray(ego, jnp.int32),
        predicted=None if predicted is None else jnp.asarray(predicted, s.dtype),
    )


def plan_all(ctrl: Controller | TwoStageController, cstates, x, true_goals, geometry: RuleGeometry = RuleGeometry(),
             priority=None, predicted=None, free: Callable | None = None, batch_size: int | None = None,
             unroll: bool = False):
    """Every vessel plans over the joint state x [A*6] with its own controller state (cstates has a
    leading [A] axis) and applies only its own first input (``priority``, ``predicted``: as in
    ``planner_params``; priority e.g. from ``hold_right_of_way``; ``predicted`` may also have a leading
    ego axis [A, A, T + 1, 2]: what each planner predicts, e.g. its own vessel along its route). ``true_goals`` [A, 2]: every
    vessel's true (local) goal; each planner knows only its own.

    ``batch_size``: how many planners run batched at once (``jax.lax.map``'s; None: all A, one ``vmap``;
    1: one after the other inside the one compiled program, in a loop). ``unroll``: the A planners traced
    one by one into the program (no loop, no batching; ``batch_size`` is then ignored). Same results
    every way, up to float rounding; which is fastest depends on A and K (``benchmarks/bench_vessels.py``).

    Returns (applied inputs [A*4], next cstates, infos with a leading [A] axis, params [A] (each
    planner's ``PlannerParams``, e.g. its estimated goals [A, A, 2]))."""
    a = x.shape[0] // roboat.STATE_DIM
    horizon = ctrl.config.horizon
    per_ego = predicted is not None and jnp.ndim(predicted) == 4

    def one(cstate, ego, pred):
        params = planner_params(x, true_goals, ego, horizon, geometry, priority, pred, free)
        u, cstate, info = ctrl.step(cstate, x, params)
        return u, cstate, info, params

    if unroll:
        outs = [one(jax.tree.map(lambda leaf: leaf[i], cstates), jnp.asarray(i), predicted[i] if per_ego else predicted)
                for i in range(a)]
        u_all, cstates, infos, params = jax.tree.map(lambda *leaves: jnp.stack(leaves), *outs)
    elif batch_size is None or batch_size >= a:
        u_all, cstates, infos, params = jax.vmap(one, in_axes=(0, 0, 0 if per_ego else None))(
            cstates, jnp.arange(a), predicted)
    else:
        if batch_size < 1:
            raise ValueError(f"batch_size must be None or >= 1, got {batch_size}")
        u_all, cstates, infos, params = jax.lax.map(
            lambda args: one(args[0], args[1], args[2] if per_ego else predicted),
            (cstates, jnp.arange(a), predicted if per_ego else None), batch_size=batch_size)
    u_all = u_all.reshape(a, a, roboat.INPUT_DIM)
    applied = u_all[jnp.arange(a), jnp.arange(a)].reshape(a * roboat.INPUT_DIM)
    return applied, cstates, infos, params


# The cost settings a scenario can run with, by name, the same for both methods: ``ours`` (our re-tuned
# weights and ranges, the defaults) and ``authors`` (the PyTorch re-implementation's: collision 100
# within 1.0 m, head-on and right of way 20, stand-on 5, head-on range 2 m, right of way 5 m, other
# vessels' goals clipped at 3 m; docs/vessels.md) and ``waiting`` (ours with the speed charged only above the
# reference: standing still costs no more than circling, so a vessel can wait at a junction) and ``hulls``
# (waiting, with a hard contact term on the hulls, the centre-distance collision term as a soft margin and
# the paper's Go-to-Goal slow-down ramp, 1 m, in the speed reference and in Go-to-Goal).
COST_VARIANTS = {
    "ours": (CostWeights(), RuleGeometry()),
    "waiting": (CostWeights(speed=0.0, overspeed=5.0), RuleGeometry()),
    "hulls": (CostWeights(speed=0.0, overspeed=5.0, collision=100.0, contact=1000.0), RuleGeometry(slow_radius=1.0)),
    "authors": (CostWeights(collision=100.0, head_on=20.0, give_way=20.0, stand_on=5.0),
                RuleGeometry(collision_radius=1.0, head_on_range=2.0, row_range=5.0, goal_clip=3.0)),
}


def cost_variant(name: str) -> tuple[CostWeights, RuleGeometry]:
    """(weights, geometry) of a named cost variant (``COST_VARIANTS``)."""
    if name not in COST_VARIANTS:
        raise ValueError(f"unknown cost variant {name!r}; choose from {list(COST_VARIANTS)}")
    return COST_VARIANTS[name]


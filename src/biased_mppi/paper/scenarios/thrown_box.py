"""The thrown-box experiment of the paper (Sec. VI), in simulation: a unicycle drives to a goal at full
speed and a box is thrown into its path halfway.

Task: start at X0 = (-5, 0) heading +x, reach GOAL = (2.7, 0); 10 Hz (DT = 0.1 s), episodes of
``num_steps`` = 100 steps (10 s). The robot is the unicycle of ``models.unicycle`` (state [x, y, theta]
in m and rad, input [v, w] with |v| <= 2 m/s, |w| <= 1 rad/s); its model is exact.

The box, a disc of radius BOX_RADIUS = 0.5 m, rests at its start until the throw, flies in a straight
line at constant speed to a landing point on the robot's line y = 0 and stays there (``Throw``,
``box_state``). Each seed draws one throw (``sample_throw``), the same for every method:
  landing point  (x_l, 0), x_l ~ U[LANDING_X]
  start          (x_l + U[START_DX], U[START_Y])
  speed          U[THROW_SPEED] m/s
  landing time   U[LANDING_TIME] s; the throw time is the landing time minus the flight time.

The controllers see the box's current position and velocity exactly (``BoxEstimate``) and predict it
at constant velocity over the horizon: at horizon step t the box is at p_b + v_b (t + 1) DT.

Cost (``running_cost``), charged on every predicted state: C = ||p - GOAL|| + COLLISION_COST = 100
while ||p - p_box|| < BOX_RADIUS + COST_MARGIN = 1.0 m (between centres). The true collision is
geometric: the robot disc (ROBOT_RADIUS = 0.25 m) overlaps the box, centres closer than 0.75 m.

Methods (both: T = 50, Sigma_s = 0.5 I, lambda_0 = 0.1, eta in [5, 10], the paper's weighting, and
the same sampler and plan filter: ``sampling``, a preset of ``core.presets``, default "white";
``describe()`` records the preset's name and the repr of the very objects the controllers got):
  biased:  Biased-MPPI with one ancillary sample, braking (the zero-velocity sequence, ``ANCILLARY``).
  mppi:    the same MPPI with Gaussian samples only (the paper's "MPPI" baseline; results files
           written before this name hold it as "classic": ``legacy_methods``).

Loop: ``loop="in-process"`` (this module: one ``lax.scan``, the box seen exactly) or ``"ros2"`` (the
controller as a ROS 2 node and a simulated base whose motion capture publishes both poses, as separate
processes: ``biased_mppi.ros``; the box's velocity is then estimated from its poses). A ros2 folder's
settings record the loop's rates, noise and watchdog, so its runs never mix with in-process ones.

Seeds: ``run(seed)`` draws the throw from ``jax.random.key(seed)`` fold_in 0 and the controller's
initial state (its sampling noise) from fold_in 1.

Record: ``EpisodeRecord`` (states, controls, controller states, box estimates, plans, shares,
fallback, throw). Metrics per run:
  collision:     the robot disc overlapped the true box at some instant (checked on SUBSTEPS = 10
                 sub-steps per control period, both moving along straight segments in between), or
                 the simulation diverged;
  min_clearance: the smallest gap between the robot disc and the box [m] (negative: penetration);
  time_to_goal:  seconds until the robot is within GOAL_TOLERANCE = 0.2 m of the goal (NaN if never);
  reached:       the goal was reached;  fallbacks: steps whose costs were all infinite;
  throw_time, throw_speed, landing_x, landing_time: the throw; lead_at_landing: the landing point's x
                 minus the robot's at the moment the box lands.
Why these ranges, the cost radius and the sampling default: ``docs/thrown-box.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.core import Controller, constant
from biased_mppi.core.controller import ControllerState
from biased_mppi.core.presets import SAMPLING_PRESETS, sampling_preset
from biased_mppi.models import unicycle
from biased_mppi.paper.scenarios.base import SingleAgentOptions, check_method, check_samples, planner_settings

__all__ = ["ThrownBoxScenario", "Throw", "BoxEstimate", "EpisodeRecord", "box_state", "sample_throw",
           "running_cost", "clearances", "X0", "GOAL", "BOX_RADIUS", "ROBOT_RADIUS", "COST_MARGIN",
           "GOAL_TOLERANCE", "SUBSTEPS", "METRICS", "RATE_METRICS", "SAMPLING", "ANCILLARY", "LOOPS"]

X0 = np.array([-5.0, 0.0, 0.0])
GOAL = np.array([2.7, 0.0])
BOX_RADIUS = 0.5  # m
ROBOT_RADIUS = 0.25  # m
COST_MARGIN = 0.5  # m, from the box's edge: the cost's indicator fires within 1.0 m of the box's centre
COLLISION_COST = 100.0
GOAL_TOLERANCE = 0.2  # m
SUBSTEPS = 10  # collision check per control period

LANDING_X = (-0.2, 0.6)  # m
START_DX = (-0.5, 0.5)  # m
START_Y = (1.5, 2.5)  # m
THROW_SPEED = (1.5, 3.0)  # m/s
LANDING_TIME = (2.2, 2.9)  # s

SAMPLING = SAMPLING_PRESETS  # the names ThrownBoxScenario.sampling accepts
LOOPS = ("in-process", "ros2")  # how ThrownBoxScenario's loop is closed


def _braking():
    return constant(jnp.zeros(2), name="braking")  # the zero-velocity sequence


# Biased-MPPI's ancillary controllers (built once per scenario; the count is known without building)
ANCILLARY = {"biased": (_braking,)}

METRICS = ("min_clearance", "time_to_goal")
RATE_METRICS = ("collision", "reached")


class Throw(NamedTuple):
    """One throw. start, landing: [2] positions of the box's centre [m]; time: [] when it leaves
    start [s]; speed: [] its constant speed in flight [m/s]."""

    start: jax.Array
    landing: jax.Array
    time: jax.Array
    speed: jax.Array

    @property
    def landing_time(self):
        """When the box comes to rest [s]."""
        return self.time + jnp.linalg.norm(jnp.asarray(self.landing) - jnp.asarray(self.start)) / self.speed


class BoxEstimate(NamedTuple):
    """What the controller knows of the box (its ``params``): position [2] and velocity [2] now."""

    position: jax.Array
    velocity: jax.Array


def sample_throw(key) -> Throw:
    """A random throw from the ranges of the module docstring (float32)."""
    keys = jax.random.split(key, 5)

    def uniform(k, bounds):
        return jax.random.uniform(k, (), jnp.float32, bounds[0], bounds[1])

    landing = jnp.stack([uniform(keys[0], LANDING_X), jnp.float32(0.0)])
    start = jnp.stack([landing[0] + uniform(keys[1], START_DX), uniform(keys[2], START_Y)])
    speed = uniform(keys[3], THROW_SPEED)
    time = uniform(keys[4], LANDING_TIME) - jnp.linalg.norm(landing - start) / speed
    return Throw(start=start, landing=landing, time=time, speed=speed)


def box_state(throw: Throw, t) -> BoxEstimate:
    """The true box at time t [s] (any shape S): position [S..., 2] and velocity [S..., 2]."""
    start, landing = jnp.asarray(throw.start), jnp.asarray(throw.landing)
    delta = landing - start
    distance = jnp.linalg.norm(delta)
    direction = delta / jnp.maximum(distance, 1e-9)
    t = jnp.asarray(t)[..., None]
    travelled = jnp.clip((t - throw.time) * throw.speed, 0.0, distance)
    flying = (t >= throw.time) & (travelled < distance)
    position = start + direction * travelled
    velocity = jnp.where(flying, direction * throw.speed, 0.0)
    return BoxEstimate(position=position, velocity=velocity)


def running_cost(x, u, t, params: BoxEstimate):
    """The paper's C on the state x [3] reached by horizon step t: distance to the goal plus 100
    while closer than BOX_RADIUS + COST_MARGIN to the box predicted at constant velocity."""
    del u
    p = x[:2]
    goal = jnp.asarray(GOAL, x.dtype)
    box = params.position + params.velocity * ((t + 1) * unicycle.DT)
    reach = BOX_RADIUS + COST_MARGIN
    hit = jnp.sum((p - box) ** 2) < reach**2
    return jnp.sqrt(jnp.sum((p - goal) ** 2)) + COLLISION_COST * hit


def clearances(states: np.ndarray, throw: Throw, substeps: int = SUBSTEPS):
    """Gaps between the robot disc and the true box [m] at every sub-step: times [N * substeps + 1]
    and gaps of the same shape, from plant states [N + 1, 3] (robot linear within a period)."""
    states = np.asarray(states, np.float64)
    n = states.shape[0] - 1
    frac = np.arange(substeps) / substeps
    p = states[:-1, None, :2] + frac[None, :, None] * (states[1:, None, :2] - states[:-1, None, :2])
    p = np.concatenate([p.reshape(-1, 2), states[-1:, :2]])
    times = np.arange(n * substeps + 1) * (unicycle.DT / substeps)
    box = np.asarray(box_state(throw, jnp.asarray(times, jnp.float32)).position, np.float64)  # float32: ~1e-6 m
    gaps = np.linalg.norm(p - box, axis=1) - BOX_RADIUS - ROBOT_RADIUS
    return times, gaps


class EpisodeRecord(NamedTuple):
    """One closed-loop run of N steps.

    states: [N + 1, 3] robot states.  controls: [N, 2] applied inputs.
    controller_states: ControllerState with a leading [N] axis, the state *before* each step.
    box_position, box_velocity: [N, 2] the box estimate given to step k (at t = k DT).
    planned_states: [N, T + 1, 3] each step's new plan rolled out.
    shares: [N, P] each proposal's weight share (the controller's ``source_names``).  fallback: [N] bool.
    throw: the run's throw (its seed's, ``ThrownBoxScenario.throw``).
    """

    states: jax.Array
    controls: jax.Array
    controller_states: ControllerState
    box_position: jax.Array
    box_velocity: jax.Array
    planned_states: jax.Array
    shares: jax.Array
    fallback: jax.Array
    throw: Throw


@dataclasses.dataclass(frozen=True)
class ThrownBoxScenario(SingleAgentOptions):
    """The thrown-box experiment as a campaign scenario (``experiments.contract.Scenario``); its planner
    options (T = 50, Sigma_s = 0.5, eta in [5, 10], lambda_0 = 0.1) are ``SingleAgentOptions``'."""

    num_steps: int = 100
    sampling: str = "white"  # a preset of SAMPLING, shared by both methods
    # How the loop is closed: "in-process" (one lax.scan, exact box) or "ros2" (the controller node and a
    # simulated base with motion capture as separate processes over ROS 2: ``biased_mppi.ros``), with the
    # ros2 loop's rates, the motion capture's position noise [m] and the base's command watchdog [s].
    loop: str = "in-process"
    rate_hz: float = 10.0
    mocap_hz: float = 100.0
    pose_noise: float = 0.0
    watchdog_s: float = 0.3
    name: str = "thrown-box"
    methods: tuple[str, ...] = ("biased", "mppi")
    legacy_methods: ClassVar[dict[str, str]] = {"classic": "mppi"}
    _setup: tuple = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.loop not in LOOPS:
            raise ValueError(f"unknown loop {self.loop!r}; choose from {list(LOOPS)}")
        if not (self.rate_hz > 0 and self.mocap_hz > 0 and self.watchdog_s > 0 and self.pose_noise >= 0):
            raise ValueError("rate_hz, mocap_hz and watchdog_s must be positive and pose_noise >= 0")
        # built once (an unknown preset fails here, before anything compiles); the controllers and
        # describe() use these very objects
        object.__setattr__(self, "_setup", sampling_preset(self.sampling))

    # ------------------------------------------------------------------ recipes
    def sampler_and_filter(self):
        """The (sampler, plan_filter or None) both methods' controllers get (``sampling_preset``)."""
        return self._setup

    def uses_samples(self, method: str) -> bool:
        return method in self.methods

    def check(self, method: str, num_samples: int | None) -> None:
        """ValueError (one line) unless (method, K) can run; builds nothing."""
        check_method(self.name, method, self.methods)
        check_samples(self.name, method, num_samples, len(ANCILLARY.get(method, ())))

    @functools.cache
    def ancillary(self, method: str) -> tuple:
        """The method's ancillary controllers (``ANCILLARY``), built once."""
        return tuple(make() for make in ANCILLARY.get(method, ()))

    def controller(self, method: str, num_samples: int, **overrides) -> Controller:
        """A fresh controller of ``method`` (``overrides``: more ``MPPIConfig`` settings)."""
        check_method(self.name, method, self.methods)
        sampler, plan_filter = self.sampler_and_filter()
        settings = {"sampler": sampler, "plan_filter": plan_filter, **overrides}
        cfg = self.mppi_config(num_samples, state_dim=3, control_dim=2, lower=unicycle.LOWER, upper=unicycle.UPPER,
                               **settings)
        return Controller(cfg, unicycle.dynamics, running_cost, ancillary=self.ancillary(method))

    @functools.lru_cache(maxsize=8)
    def _controller(self, method: str, num_samples: int) -> Controller:
        """The controller that runs (and that ``describe`` reads), built once per (method, K)."""
        self.check(method, num_samples)
        return self.controller(method, num_samples)

    def describe(self, method: str, num_samples: int | None) -> dict:
        """The settings (method, K) runs with, read from its controller."""
        ctrl = self._controller(method, num_samples)
        cfg = ctrl.config
        return {
            "num_steps": self.num_steps, "dt": unicycle.DT, "x0": X0.tolist(), "goal": GOAL.tolist(),
            "v_max": unicycle.V_MAX, "w_max": unicycle.W_MAX, "box_radius": BOX_RADIUS,
            "robot_radius": ROBOT_RADIUS, "cost_radius": BOX_RADIUS + COST_MARGIN, "collision_cost": COLLISION_COST,
            "throw": {"landing_x": LANDING_X, "start_dx": START_DX, "start_y": START_Y, "speed": THROW_SPEED,
                      "landing_time": LANDING_TIME},
            **planner_settings(ctrl),
            "sampling": self.sampling, "sampler": repr(cfg.sampler),
            "plan_filter": None if cfg.plan_filter is None else repr(cfg.plan_filter),
            **({} if self.loop == "in-process" else {"loop": {
                "kind": self.loop, "rate_hz": self.rate_hz, "mocap_hz": self.mocap_hz, "pose_noise": self.pose_noise,
                "watchdog_s": self.watchdog_s}}),
        }

    # ------------------------------------------------------------------ episodes
    def throw(self, seed: int) -> Throw:
        """The throw of one seed (the same for every method)."""
        return sample_throw(jax.random.fold_in(jax.random.key(seed), 0))

    def episode(self, ctrl: Controller, state: ControllerState, throw: Throw) -> EpisodeRecord:
        """The closed loop from X0 for ``num_steps`` steps against ``throw`` (traceable: one scan)."""
        x0 = jnp.asarray(X0, jnp.dtype(ctrl.config.dtype))

        def body(carry, k):
            cstate, x = carry
            box = box_state(throw, k * unicycle.DT)
            estimate = BoxEstimate(box.position.astype(x.dtype), box.velocity.astype(x.dtype))
            u, next_cstate, info = ctrl.step(cstate, x, estimate)
            x_next = unicycle.dynamics(x, u).astype(x.dtype)
            out = (x_next, u, cstate, estimate.position, estimate.velocity, info.planned_states, info.shares,
                   info.fallback)
            return (next_cstate, x_next), out

        _, (xs, us, cstates, bpos, bvel, planned, shares, fallback) = jax.lax.scan(
            body, (state, x0), jnp.arange(self.num_steps)
        )
        return EpisodeRecord(states=jnp.concatenate([x0[None], xs]), controls=us, controller_states=cstates,
                             box_position=bpos, box_velocity=bvel, planned_states=planned, shares=shares,
                             fallback=fallback, throw=throw)

    def episode_fn(self, method: str, num_samples: int, record_plans: bool = False):
        """(controller, ``run(seed) -> EpisodeRecord``) against the seed's throw; compiled once and
        reused for every seed. Plans are always recorded (``record_plans`` changes nothing)."""
        del record_plans
        if self.loop != "in-process":
            raise ValueError(f"a {self.loop} thrown-box run is not an in-process episode: run it with "
                             f"biased-mppi ros thrown-box (biased_mppi.paper.ros.campaign)")
        return self._episode_fn(method, num_samples)

    @functools.lru_cache(maxsize=4)  # the report replays runs the campaign just compiled
    def _episode_fn(self, method: str, num_samples: int):
        ctrl = self._controller(method, num_samples)

        def episode(seed_key, throw):
            return self.episode(ctrl, ctrl.init(jax.random.fold_in(seed_key, 1)), throw)

        jitted = jax.jit(episode)

        def run(seed: int) -> EpisodeRecord:
            return jitted(jax.random.key(seed), self.throw(seed))

        return ctrl, run

    def metrics(self, record: EpisodeRecord) -> dict:
        """The run's metrics (module docstring) from its robot states [N + 1, 3], throw and fallbacks."""
        states = np.asarray(record.states, np.float64)
        throw = record.throw
        fallbacks = int(np.asarray(record.fallback).sum())
        finite = bool(np.all(np.isfinite(states)))
        times, gaps = clearances(states, throw)
        to_goal = np.linalg.norm(states[:, :2] - GOAL, axis=1)
        at_goal = np.flatnonzero(to_goal < GOAL_TOLERANCE)
        landing_time = float(throw.landing_time)
        robot_x = np.interp(landing_time, np.arange(len(states)) * unicycle.DT, states[:, 0])
        return {
            "collision": bool((not finite) or gaps.min() < 0.0),
            "min_clearance": float(gaps.min()) if finite else -math.inf,
            "time_to_goal": float(at_goal[0] * unicycle.DT) if at_goal.size else math.nan,
            "reached": bool(at_goal.size),
            "fallbacks": int(fallbacks),
            "throw_time": float(throw.time),
            "throw_speed": float(throw.speed),
            "landing_x": float(throw.landing[0]),
            "landing_time": landing_time,
            "lead_at_landing": float(throw.landing[0] - robot_x),
        }

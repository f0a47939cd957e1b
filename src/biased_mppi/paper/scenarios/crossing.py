"""The crossing experiment of the paper (Sec. V-A, Table I): two vessels must cross each other's paths.

Setup: two identical quarter-scale Roboats (``models.roboat``, exact model for planner and plant,
10 Hz, DT = 0.1 s; joint state [A*6] vessel-major [x, y, psi, u, v, r] in m, rad, m/s, rad/s; joint
input [A*4] thrusts in N) start at rest on perpendicular straight paths that intersect at the origin:
  vessel 0 (GIVE_WAY): from (-D, 0) heading +x (psi = 0) to its goal (D, 0);
  vessel 1 (STAND_ON): from (0, -D) heading +y (psi = pi/2) to its goal (0, D);   D = 8.5 m.
Vessel 1 comes from vessel 0's starboard (right) side, so it has the right of way. Each vessel's
global path is the straight line from its (jittered) start to its goal (``paths``); it follows the
local goal ``lookahead`` = LOOKAHEAD = 20 m ahead of its nearest path point (``maps.local_goal``),
re-computed every control period.

Seeds: ``start(seed)`` jitters both starts (``np.random.default_rng([seed, 0])``): along the path
U(START_ALONG) m, across it U(START_LATERAL) m, heading U(START_HEADING) rad, the same for every
method; planner a's initial state (its sampling noise) comes from ``jax.random.key(seed)`` fold_in
1 + a.

Planners (``scenarios.ia_mppi``): every vessel plans for both and applies its own first input; the
other vessel's goal is estimated at constant velocity, clipped at ``RuleGeometry.goal_clip``. Both
methods share the sampling stages (``stages``: "two-stage", IA-MPPI's, ``core.multiagent``, or
"joint"), the noise (``sampling``: a preset of ``core.presets``, default "knots10") and the
costs (``costs``: a variant of ``ia_mppi.COST_VARIANTS``, default "hulls"), built once per scenario:
  biased:  Biased-IA-MPPI: T = 100, Sigma_s = diag(6, 6, 0.12, 0.12) per vessel, lambda_0 = 10,
           eta in [5, 10], the paper's weighting, plus the four ancillary controllers Go-Slow,
           Go-Fast, Braking, Go-to-Goal (``vessel_base.ancillary_recipe``): per vessel with two stages
           (each vessel's own version joins its pool, and one joint sample per controller has every
           vessel on it), one joint sample per controller with one joint stage. The trackers of Braking
           and Go-to-Goal start every plan as ``tracker_start`` says (``ancillary.hinf.STARTS``:
           "motion", the default, from the thrust that holds the vessel's velocity; "rest", from zero).
  ia-mppi: IA-MPPI: the same with Gaussian samples around the previous plan only (results files
           written before this name hold it as "classic": ``legacy_methods``).
``describe()`` reads these settings from the planner that runs and the scenario's cost objects (and
records ``tracker_start`` for the methods with trackers).
Episodes last until both vessels have arrived, a collision, or ``num_steps`` = NUM_STEPS (300 steps,
30 s); they are simulated in chunks of ``chunk`` = 50 steps and stop after the chunk in which that
happens.

Record: ``CrossingRecord``. Metrics per run:
  collision:      the hulls (rectangles LENGTH x WIDTH = 0.90 m x 0.45 m centred on each vessel's
                  position and aligned with its heading) overlap at some instant, checked on
                  SUBSTEPS = 10 instants per control period (poses interpolated linearly), or the
                  simulation diverged;
  min_distance:   the smallest centre distance [m];
  give_way_violation: the give-way vessel crosses the stand-on vessel's path (its straight line from
                  start to goal) ahead of it: at the crossing instant the stand-on vessel has not yet
                  reached the crossing point and is less than AHEAD = 6 m before it along its path;
  head_on_violation: at some step the vessels meet head-on with the other on a vessel's starboard
                  side (``ia_mppi.head_on_flags``: within 4 m, opposite headings within 45 deg, both
                  moving);
  rule_violation: either of the two;
  arrived:        both came within ARRIVAL_RADIUS = 0.5 m of their goals (first passage);
  success:        arrived and no collision;
  time_to_arrival: seconds until the later of the two first arrived (NaN unless arrived);
  distance_travelled: path length of each vessel from its start to its first arrival, averaged over
                  the two [m] (NaN unless arrived);
  stand_on_first: the stand-on vessel crossed the give-way vessel's path first;
  fallbacks:      planner steps whose costs were all infinite (both planners summed); steps: the
                  episode's length.
Why these settings, and what they measured: ``docs/vessels.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.core import Controller
from biased_mppi.loop import run_in_chunks
from biased_mppi.maps import local_goal
from biased_mppi.models import roboat
from biased_mppi.paper.scenarios import ia_mppi
from biased_mppi.paper.scenarios.vessel_base import (CHUNK, LOOKAHEAD, VesselScenario, ancillary_recipe, finite_prefix,
                                               hulls_overlap, interpolate_poses, path_length, poses, time_chunk)

__all__ = ["CrossingScenario", "CrossingRecord", "crossing_events",
           "GOALS", "NOMINAL_STARTS", "GIVE_WAY", "STAND_ON", "ARRIVAL_RADIUS", "AHEAD", "SUBSTEPS",
           "METRICS", "RATE_METRICS", "NUM_AGENTS", "TYPICAL_STEPS", "CHUNK", "LOOKAHEAD"]

NUM_AGENTS = 2
D = 8.5  # m, start and goal distance from the intersection
NOMINAL_STARTS = np.array([[-D, 0.0, 0.0], [0.0, -D, np.pi / 2]])  # [A, 3] x, y, psi
GOALS = np.array([[D, 0.0], [0.0, D]])  # [A, 2]
GIVE_WAY, STAND_ON = 0, 1
START_ALONG = (-1.0, 1.0)  # m
START_LATERAL = (-0.2, 0.2)  # m
START_HEADING = (-0.05, 0.05)  # rad
ARRIVAL_RADIUS = 0.5  # m
PATH_SPACING = 0.5  # m between global-path points
PATH_POINTS = 64  # global paths are padded to this many points (32 m)
AHEAD = ia_mppi.RuleGeometry().give_way_ahead  # m, 6
SUBSTEPS = 10
NUM_STEPS = 300
TYPICAL_STEPS = 180  # the mean episode length of the committed Table I campaign (for duration estimates)

METRICS = ("time_to_arrival", "distance_travelled", "min_distance")
RATE_METRICS = ("collision", "rule_violation", "success")


class _ChunkOutputs(NamedTuple):
    """What one closed-loop step of ``chunk_fn`` returns (stacked over the chunk's steps)."""

    states: jax.Array
    controls: jax.Array
    planned_states: jax.Array | None
    estimated_goals: jax.Array
    priority: jax.Array
    shares: jax.Array
    eta: jax.Array
    fallback: jax.Array


class CrossingRecord(NamedTuple):
    """One closed-loop run of N steps (N <= num_steps: it stops early), A vessels, horizon T.

    states: [N + 1, A*6] the joint plant state.  controls: [N, A*4] the applied thrusts.
    planned_states: [N, A, T + 1, A*6] each planner's new joint plan rolled out (its own plan and
      its prediction of the others), or None unless recorded.
    estimated_goals: [N, A, A, 2] planner a's goals for every vessel (its own: its true local goal).
    priority: [N, A, A] the right-of-way flags (held, ``ia_mppi.hold_right_of_way``) at each step.  shares: [N, A, P] weight share of each
    proposal per planner.  eta: [N, A].  fallback: [N, A] bool.
    """

    states: np.ndarray
    controls: np.ndarray
    planned_states: np.ndarray | None
    estimated_goals: np.ndarray
    priority: np.ndarray
    shares: np.ndarray
    eta: np.ndarray
    fallback: np.ndarray


# ---------------------------------------------------------------------- geometry of the metrics
def crossing_events(positions: np.ndarray, crosser: int, owner: int, track_start: np.ndarray, track_end: np.ndarray):
    """When vessel ``crosser`` crosses ``owner``'s track (the line track_start -> track_end).

    positions: [L, A, 2] (one per instant). Returns a list of (instant index as a float, the owner's
    along-track position minus the crossing point's [m] (negative: owner not there yet), the vessels'
    distance [m]) for every crossing, linearly interpolated between instants."""
    direction = (track_end - track_start) / np.linalg.norm(track_end - track_start)
    normal = np.array([-direction[1], direction[0]])
    side = (positions[:, crosser] - track_start) @ normal
    events = []
    positive = side > 0  # a point exactly on the line counts as the negative side
    for k in np.flatnonzero(positive[:-1] != positive[1:]):
        frac = side[k] / (side[k] - side[k + 1])
        p = positions[k] + frac * (positions[k + 1] - positions[k])  # [A, 2]
        point = (p[crosser] - track_start) @ direction
        owner_along = (p[owner] - track_start) @ direction
        events.append((k + frac, float(owner_along - point), float(np.linalg.norm(p[crosser] - p[owner]))))
    return events


# ---------------------------------------------------------------------- the scenario
@dataclasses.dataclass(frozen=True)
class CrossingScenario(VesselScenario):
    """The crossing experiment as a campaign scenario (``experiments.contract.Scenario``): a
    ``VesselScenario`` (the options, sampling, costs and planners both methods share) of two vessels;
    ``coriolis``: the planners' model and the plant keep the Coriolis terms (``models.roboat``)."""

    num_agents: ClassVar[int] = NUM_AGENTS
    num_steps: int = NUM_STEPS
    coriolis: bool = False
    name: str = "crossing"
    methods: tuple[str, ...] = ("biased", "ia-mppi")
    legacy_methods: ClassVar[dict[str, str]] = {"classic": "ia-mppi"}

    @property
    def model(self) -> roboat.RoboatParams:
        """The vessel model of the planners and of the simulated plant."""
        return roboat.NOMINAL if self.coriolis else roboat.WITHOUT_CORIOLIS

    # ------------------------------------------------------------------ recipes
    def _ancillary_recipe(self, method: str) -> tuple:
        """The four of ``vessel_base.ancillary_recipe`` for biased (per vessel for the two-stage sampler,
        joint for one joint stage), none for ia-mppi."""
        return ancillary_recipe(self.stages, NUM_AGENTS, start=self.tracker_start,
                                slow_radius=self.cost_settings()[1].slow_radius) if method == "biased" else ()

    def describe(self, method: str, num_samples: int | None) -> dict:
        """The settings (method, K) runs with, read from its planner and the scenario's cost objects."""
        ctrl = self._controller(method, num_samples)
        return {
            "num_steps": self.num_steps, "dt": roboat.DT, "starts": NOMINAL_STARTS.tolist(), "goals": GOALS.tolist(),
            "jitter": {"along": START_ALONG, "lateral": START_LATERAL, "heading": START_HEADING},
            **self.describe_planner(ctrl), **self.describe_costs(),
            "coriolis": self.model.coriolis, "arrival_radius": ARRIVAL_RADIUS, "hull": [roboat.LENGTH, roboat.WIDTH],
            "global_paths": "straight, start to goal", "lookahead": self.lookahead,
        }

    def paths(self, start: np.ndarray) -> np.ndarray:
        """Global paths [A, PATH_POINTS, 2]: straight from each vessel's start position (x0 [A*6]) to its
        goal, a point every PATH_SPACING m, padded with the goal."""
        positions = np.asarray(start, np.float64).reshape(NUM_AGENTS, roboat.STATE_DIM)[:, :2]
        out = np.empty((NUM_AGENTS, PATH_POINTS, 2))
        for a in range(NUM_AGENTS):
            length = float(np.linalg.norm(GOALS[a] - positions[a]))
            count = int(np.ceil(length / PATH_SPACING)) + 1
            if count > PATH_POINTS:
                raise ValueError(f"a global path of {count} points exceeds PATH_POINTS = {PATH_POINTS}")
            frac = np.minimum(np.arange(PATH_POINTS) / (count - 1), 1.0)[:, None]
            out[a] = positions[a] + frac * (GOALS[a] - positions[a])
        return out.astype(np.float32)

    def start(self, seed: int) -> np.ndarray:
        """The joint start state [A*6] of one seed (at rest; the same for every method)."""
        rng = np.random.default_rng([seed, 0])
        x0 = np.zeros((NUM_AGENTS, roboat.STATE_DIM))
        for a, (px, py, psi) in enumerate(NOMINAL_STARTS):
            along, lateral = rng.uniform(*START_ALONG), rng.uniform(*START_LATERAL)
            h = np.array([np.cos(psi), np.sin(psi)])
            x0[a, :2] = np.array([px, py]) + along * h + lateral * np.array([-h[1], h[0]])
            x0[a, 2] = psi + rng.uniform(*START_HEADING)
        return x0.reshape(-1).astype(np.float32)

    # ------------------------------------------------------------------ episodes
    def chunk_fn(self, ctrl: Controller, record_plans: bool = False):
        """A jitted ``(carry, paths [A, P, 2]) -> (carry, outputs)`` running ``chunk`` closed-loop steps;
        carry = (controller states [A], joint state [A*6], held right-of-way flags [A, A])."""
        dyn = roboat.joint_dynamics(NUM_AGENTS, self.model)
        geometry = self.cost_settings()[1]
        unroll = self.plans_unrolled()
        lookahead = self.lookahead

        def body(carry, _, paths):
            cstates, x, held = carry
            positions = x.reshape(NUM_AGENTS, roboat.STATE_DIM)[:, :2]
            goals = jax.vmap(local_goal, (0, 0, None))(paths, positions, lookahead)
            held = ia_mppi.hold_right_of_way(held, x, geometry)
            u, cstates, infos, params = ia_mppi.plan_all(ctrl, cstates, x, goals, geometry, priority=held,
                                                         unroll=unroll)
            x_next = dyn(x, u, None)
            out = _ChunkOutputs(x_next, u, infos.planned_states if record_plans else None, params.goals, held,
                                infos.shares, infos.eta, infos.fallback)
            return (cstates, x_next, held), out

        def run(carry, paths):
            """carry: (cstates, x [A*6], held right of way [A, A]); paths [A, P, 2]."""
            return jax.lax.scan(functools.partial(body, paths=paths), carry, None, length=self.chunk)

        return jax.jit(run)

    def episode_fn(self, method: str, num_samples: int, record_plans: bool = False):
        """(controller, ``run(seed) -> CrossingRecord``); compiles once, reused for every seed
        (``record_plans``: keep every planner's plan in the record)."""
        ctrl = self._controller(method, num_samples)
        chunk = self.chunk_fn(ctrl, record_plans)

        def run(seed: int) -> CrossingRecord:
            key = jax.random.key(seed)
            cstates = jax.vmap(lambda a: ctrl.init(jax.random.fold_in(key, 1 + a)))(jnp.arange(NUM_AGENTS))
            x = jnp.asarray(self.start(seed))
            carry = (cstates, x, jnp.zeros((NUM_AGENTS, NUM_AGENTS), x.dtype))
            states, out = run_in_chunks(chunk, carry, x, self.num_steps, self.chunk, self._finished,
                                        jnp.asarray(self.paths(self.start(seed))))
            return CrossingRecord(**{**out._asdict(), "states": states})

        return ctrl, run

    def step_seconds(self, method: str, num_samples: int, steps: int = 5) -> tuple[float, float]:
        """Wall seconds of one closed-loop step (both planners), timed over ``steps`` steps after
        compiling, and the seconds compiling took (for the CLI's duration estimate)."""
        ctrl = self.controller(method, num_samples)
        fn = dataclasses.replace(self, chunk=steps).chunk_fn(ctrl)
        key = jax.random.key(0)
        cstates = jax.vmap(lambda a: ctrl.init(jax.random.fold_in(key, a)))(jnp.arange(NUM_AGENTS))
        x = jnp.asarray(self.start(0))
        carry = (cstates, x, jnp.zeros((NUM_AGENTS, NUM_AGENTS), x.dtype))
        return time_chunk(fn, (carry, jnp.asarray(self.paths(self.start(0)))), steps)

    # ------------------------------------------------------------------ metrics
    def _finished(self, states: np.ndarray) -> bool:
        pose = poses(states)
        dist = np.linalg.norm(pose[:, :, :2] - GOALS[None], axis=2)
        if np.all((dist < ARRIVAL_RADIUS).any(axis=0)):
            return True
        if not np.all(np.isfinite(pose)):
            return True
        return bool(hulls_overlap(pose[:, 0], pose[:, 1]).any())

    def metrics(self, record: CrossingRecord) -> dict:
        """The run's metrics (module docstring) from its joint states [N + 1, A*6] and fallbacks."""
        states = np.asarray(record.states, np.float64)
        fallbacks = int(np.asarray(record.fallback).sum())
        n = len(states) - 1
        pose = poses(states)
        finite, keep = finite_prefix(pose)
        pose = pose[:keep]
        fine = interpolate_poses(pose, SUBSTEPS)
        collision = (not finite) or bool(hulls_overlap(fine[:, 0], fine[:, 1]).any())
        min_distance = float(np.linalg.norm(fine[:, 0, :2] - fine[:, 1, :2], axis=1).min())

        starts = pose[0, :, :2]
        gw = crossing_events(fine[:, :, :2], GIVE_WAY, STAND_ON, starts[STAND_ON], GOALS[STAND_ON])
        so = crossing_events(fine[:, :, :2], STAND_ON, GIVE_WAY, starts[GIVE_WAY], GOALS[GIVE_WAY])
        give_way_violation = any(-AHEAD < gap < 0.0 for _, gap, _ in gw)
        first_gw = gw[0][0] if gw else math.inf
        first_so = so[0][0] if so else math.inf
        head_on = self._head_on(states[:keep])
        dist_goal = np.linalg.norm(pose[:, :, :2] - GOALS[None], axis=2)  # [N + 1, A]
        reached = (dist_goal < ARRIVAL_RADIUS).any(axis=0)
        arrived = bool(reached.all())
        if arrived:
            first = np.argmax(dist_goal < ARRIVAL_RADIUS, axis=0)  # [A]
            time_to_arrival = float(first.max() * roboat.DT)
            distance = float(np.mean([path_length(pose[: first[a] + 1, a, :2]) for a in range(NUM_AGENTS)]))
        else:
            time_to_arrival = distance = math.nan
        return {
            "collision": collision,
            "min_distance": min_distance,
            "give_way_violation": bool(give_way_violation),
            "head_on_violation": bool(head_on),
            "rule_violation": bool(give_way_violation or head_on),
            "arrived": arrived,
            "success": bool(arrived and not collision),
            "time_to_arrival": time_to_arrival,
            "distance_travelled": distance,
            "stand_on_first": bool(first_so < first_gw),
            "fallbacks": int(fallbacks),
            "steps": int(n),
        }

    @staticmethod
    def _head_on(states: np.ndarray) -> bool:
        x = jnp.asarray(states, jnp.float32)

        def flags(xk):
            vs = ia_mppi.split(xk, NUM_AGENTS)
            return jnp.stack([ia_mppi.head_on_flags(vs[i], vs[j]) for i in range(NUM_AGENTS)
                              for j in range(NUM_AGENTS) if i != j])

        return bool(np.asarray(jax.vmap(flags)(x)).any())

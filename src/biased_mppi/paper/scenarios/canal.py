"""The canal experiment of the paper (Sec. V-B, Table II): four vessels in an urban canal.

Map: our stand-in for the paper's Herengracht section (``maps.load_canal(map_name)``: a 139 x 71 m
3-way junction whose west arm and south branch pass under bridges that narrow the 12 m channel to
6 m). Collision checking uses the map's polygons (shapely, exact); the planners' static-obstacle cost
and goal step-back use a 0.1 m mask of its distance field (``CanalMap.clearance_mask``, one gather).
Vessels, states and inputs as in ``scenarios.crossing`` (``models.roboat``, 10 Hz, joint state [A*6]).

Layouts (``layout(seed)``, drawn with ``np.random.default_rng([seed, 0])``: the same for every method):
  starts: every branch gets at least one vessel (a random permutation of BRANCHES plus one more at
          random); a vessel starts at rest at a distance U(SLOTS[branch]) m from the junction along its
          branch's centre line, U(+-LATERAL) m across it, heading towards the junction
          (+- U(START_HEADING) rad). The west and south slots lie beyond the bridges.
  goals:  in one of the two other branches (at random), placed like the starts.
  Starts are at least MIN_SEPARATION m apart, goals too, every goal at least GOAL_CLEARANCE m
  from every start, and no branch holds more than MAX_GOALS_PER_BRANCH goals (a draw that breaks
  these is drawn again).
Each vessel has a global path from its start to its goal along the branch centre lines via the
junction (``CanalMap.global_path``, padded to PATH_POINTS) and follows the local goal ``lookahead`` =
LOOKAHEAD m further along it (``maps.local_goal``), re-computed every control period. Planner a's
initial state (its sampling noise) comes from ``jax.random.key(seed)`` fold_in 1 + a.

Planners (``scenarios.ia_mppi``; every vessel plans for all four and applies its own first input;
the others' goals are estimated at constant velocity, clipped at ``RuleGeometry.goal_clip``, and
stepped back along the line to the first point at least WALL_CLEARANCE from land). All methods share
the sampling stages (``stages``: "two-stage", whose stage 1 discards a vessel's samples that come within
WALL_CLEARANCE of land, or "joint"), the noise (``sampling``, default "knots10") and the costs
(``costs``, default "ours"), built once per scenario:
  biased:  Biased-IA-MPPI: T = 100, Sigma_s = diag(6, 6, 0.12, 0.12) per vessel, lambda_0 = 10,
           eta in [5, 10], the paper's weighting, with five ancillary controllers
           (``vessel_base.ancillary_recipe``): the crossing's Go-Slow, Go-Fast, Braking and Go-to-Goal,
           and the learned one: a vessel's trajectory predicted by ``predictors.trajectory`` tracked by
           the H-infinity controller. Each planner predicts its own vessel along its own global path
           (which only it knows) and the others from their last second (HISTORY states) and the map.
           ``learned=False``: the four only. The trackers (Braking, Go-to-Goal, the learned one) start
           every plan as ``tracker_start`` says (``ancillary.hinf.STARTS``, default "motion").
  ia-mppi: IA-MPPI: the same with Gaussian samples around the previous plan only (results files
           written before this name hold it as "classic": ``legacy_methods``).
  biased-no-learned (ABLATION): Biased-IA-MPPI without the learned ancillary.
``describe()`` reads these settings from the planner that runs and the scenario's objects.
Cost: ``ia_mppi`` plus the static-obstacle term obstacle(p) = [sdf(p) < WALL_CLEARANCE] (a vessel's
centre within WALL_CLEARANCE m of land; weight ``CostWeights.obstacle`` = 1000 per step).

Episodes end when every vessel has arrived, at a collision, or at ``num_steps`` = NUM_STEPS (1200
steps, 120 s: the time limit); they are simulated in chunks of ``chunk`` = CHUNK steps and stop after
the chunk in which that happens.

Record: ``CanalRecord`` (with its ``CanalLayout`` and the names of its weight shares). Metrics per
run (instants: SUBSTEPS per control period, poses interpolated linearly):
  vessel_collision: two hulls (LENGTH x WIDTH rectangles) overlap at some instant;
  wall_collision:   a hull intersects land (the map's polygons, shapely) at some instant;
  collision:        either (or the simulation diverged);
  arrived:          every vessel came within ARRIVAL_RADIUS of its goal (first passage);
  success:          arrived and no collision;
  deadlock:         the time limit was reached with no collision and not every vessel at its goal;
  head_on_violation / give_way_violation / rule_violation: as in the crossing experiment but for
                    every ordered pair: a head-on meeting on the wrong side (``ia_mppi.head_on_flags``),
                    or a vessel i crossing the course line of a vessel j that has the right of way over
                    it (held flags, ``ia_mppi.hold_right_of_way``, recomputed from the states) less
                    than AHEAD m ahead of j, between two control instants;
  time_to_arrival:  seconds until the last vessel first arrived (NaN unless arrived);
  distance_travelled: path length of each vessel from its start to its first arrival, averaged over
                    the vessels [m] (NaN unless arrived);
  arrived_count, min_distance (centres), min_wall_clearance (centres, signed), fallbacks, steps;
  branches: "start-goal" branch of every vessel;
  shares / own_shares: the planners' weight by source, over the joint samples / on their own
                    vessel's part, averaged over the steps and the four planners (None without).
Measured campaigns and the ablation of the learned ancillary: ``docs/canal.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import shapely

from biased_mppi.core import Controller
from biased_mppi.loop import run_in_chunks
from biased_mppi.maps import CanalMap, load_canal, local_goal
from biased_mppi.models import roboat
from biased_mppi.paper.scenarios import ia_mppi
from biased_mppi.paper.scenarios.vessel_base import (CHUNK, LOOKAHEAD, VesselScenario, ancillary_recipe, finite_prefix,
                                               hull_corners, interpolate_poses, min_pair_distance, path_length, poses,
                                               time_chunk, vessel_hits)

__all__ = ["CanalScenario", "ABLATION", "CanalLayout", "CanalRecord", "wall_hits",
           "give_way_violations", "NUM_AGENTS", "BRANCHES", "SLOTS", "ARRIVAL_RADIUS", "LOOKAHEAD",
           "WALL_CLEARANCE", "METRICS", "RATE_METRICS", "TYPICAL_STEPS", "PATH_POINTS", "CHUNK"]

NUM_AGENTS = 4
BRANCHES = ("west", "east", "south")
SLOTS = {"west": (42.0, 50.0), "east": (22.0, 36.0), "south": (38.0, 44.0)}  # m from the junction
LATERAL = 2.0  # m
START_HEADING = 0.1  # rad
MIN_SEPARATION = 5.0  # m
GOAL_CLEARANCE = 3.0  # m
MAX_GOALS_PER_BRANCH = 2
ARRIVAL_RADIUS = 1.0  # m
WALL_CLEARANCE = 0.7  # m (the hull's half diagonal is 0.50 m)
AHEAD = ia_mppi.RuleGeometry().give_way_ahead
SUBSTEPS = 10
NUM_STEPS = 1200  # 120 s
PATH_SPACING = 0.5  # m
PATH_POINTS = 320  # global paths are padded to this many points (160 m)
TYPICAL_STEPS = 1000  # the typical episode length of the committed Table II campaign (for duration estimates)

ABLATION = "biased-no-learned"  # Biased-IA-MPPI without the learned ancillary (the ablation's method)
METRICS = ("time_to_arrival", "distance_travelled")
RATE_METRICS = ("success", "deadlock", "collision", "rule_violation")


class CanalLayout(NamedTuple):
    """One seed's starts [A*6] (at rest), goals [A, 2], global paths [A, PATH_POINTS, 2] (padded with
    the goal) and the branches [(start, goal)] of every vessel."""

    start: np.ndarray
    goals: np.ndarray
    paths: np.ndarray
    branches: list


class _ChunkOutputs(NamedTuple):
    """What one closed-loop step of ``chunk_fn`` returns (stacked over the chunk's steps)."""

    states: jax.Array
    controls: jax.Array
    local_goals: jax.Array
    planned_states: jax.Array | None
    predicted: jax.Array | None
    priority: jax.Array
    shares: jax.Array
    own_shares: jax.Array | None
    eta: jax.Array
    fallback: jax.Array


class CanalRecord(NamedTuple):
    """One closed-loop run of N steps, A vessels, horizon T, of one seed's ``layout``.

    states: [N + 1, A*6].  controls: [N, A*4].  local_goals: [N, A, 2] the true local goals.
    planned_states: [N, A, T + 1, A*6] or None.  predicted: [N, A, T + 1, 2] each vessel's learned
    prediction along its own route, as its planner saw it (biased with the learned ancillary and
    recorded plans only, else None).
    priority: [N, A, A] the held right-of-way flags.  shares: [N, A, P] each planner's weight by
    the source of its joint samples (``source_names``).  own_shares: [N, A, P'] each planner's weight
    on its own vessel's part by source (``agent_source_names``: ancillary j alone or recombined,
    'plan', 'gaussian'; two-stage only, else None).  eta: [N, A].  fallback: [N, A] bool.
    layout: the seed's ``CanalLayout``.  source_names: [P] the names of ``shares``' last axis.
    own_source_names: [P'] those of ``own_shares`` (() without them).
    """

    states: np.ndarray
    controls: np.ndarray
    local_goals: np.ndarray
    planned_states: np.ndarray | None
    predicted: np.ndarray | None
    priority: np.ndarray
    shares: np.ndarray
    own_shares: np.ndarray | None
    eta: np.ndarray
    fallback: np.ndarray
    layout: CanalLayout
    source_names: tuple[str, ...]
    own_source_names: tuple[str, ...]


# ---------------------------------------------------------------------- geometry of the metrics
def wall_hits(canal: CanalMap, pose: np.ndarray) -> np.ndarray:
    """[L, A] bool: the hull at each pose [L, A, 3] intersects land (exact, shapely). Only hulls
    whose centre is within the half diagonal (plus the distance field's error) of land are tested."""
    pose = np.asarray(pose, np.float64)
    hits = np.zeros(pose.shape[:2], bool)
    centres = pose[..., :2].reshape(-1, 2)
    sdf = np.asarray(canal.distance_field(jnp.asarray(centres, jnp.float32))).reshape(pose.shape[:2])
    near = sdf < 0.5 * math.hypot(roboat.LENGTH, roboat.WIDTH) + 0.2
    if near.any():
        land = _prepared_land(canal)
        polygons = shapely.polygons(hull_corners(pose[near]))
        hits[near] = shapely.intersects(land, polygons)
    return hits


@functools.cache
def _prepared_land(canal: CanalMap):
    land = canal.land
    shapely.prepare(land)
    return land


def give_way_violations(states: np.ndarray, priority: np.ndarray, ahead: float = AHEAD) -> np.ndarray:
    """[N, A, A] bool: between instants k and k + 1, vessel i crossed the course line of j (j's
    position and heading at k) less than ``ahead`` m ahead of j, while j had the right of way over
    i (priority [N, A, A] at k). states: [N + 1, A*6]."""
    s = np.asarray(states, np.float64).reshape(len(states), -1, roboat.STATE_DIM)
    p, psi = s[:, :, :2], s[:, :, 2]
    d = np.stack([np.cos(psi[:-1]), np.sin(psi[:-1])], -1)  # [N, A(j), 2]
    rel0 = p[:-1, :, None] - p[:-1, None, :]  # [N, i, j]: p_i(k) - p_j(k)
    rel1 = p[1:, :, None] - p[:-1, None, :]  # p_i(k + 1) - p_j(k)
    dj = d[:, None, :, :]
    lat0 = dj[..., 0] * rel0[..., 1] - dj[..., 1] * rel0[..., 0]
    lat1 = dj[..., 0] * rel1[..., 1] - dj[..., 1] * rel1[..., 0]
    along = np.sum(dj * rel1, -1)
    crossed = (lat0 > 0) != (lat1 > 0)
    return crossed & (along > 0) & (along < ahead) & (np.asarray(priority) > 0)


# ---------------------------------------------------------------------- the scenario
@dataclasses.dataclass(frozen=True)
class CanalScenario(VesselScenario):
    """The canal experiment as a campaign scenario (``experiments.contract.Scenario``): a ``VesselScenario``
    (the options, sampling, costs and planners every method shares) of four vessels on the map
    ``map_name`` (``maps.load_canal``); ``learned``: Biased-IA-MPPI has the learned ancillary controller
    (the ablation never has it); ``predictor``: the shipped weights it tracks (``trajectory.SHIPPED``)."""

    num_agents: ClassVar[int] = NUM_AGENTS
    num_steps: int = NUM_STEPS
    learned: bool = True
    # The learned ancillary's weights: "v3" (interaction-aware, trained on goal-directed episodes: Table II's
    # rerun, results/canal) or "v2" (route-conditioned, what results/canal-from-rest ran; docs/predictor.md)
    predictor: str = "v3"
    map_name: str = "herengracht_standin"
    name: str = "canal"
    methods: tuple[str, ...] = ("biased", "ia-mppi", ABLATION)
    legacy_methods: ClassVar[dict[str, str]] = {"classic": "ia-mppi"}

    def __post_init__(self):
        super().__post_init__()
        from biased_mppi.predictors.trajectory import SHIPPED

        if self.predictor not in SHIPPED:
            raise ValueError(f"predictor must be one of {list(SHIPPED)}, got {self.predictor!r}")

    @property
    def canal(self) -> CanalMap:
        return load_canal(self.map_name)

    @property
    def model(self) -> roboat.RoboatParams:
        return roboat.WITHOUT_CORIOLIS

    # ------------------------------------------------------------------ layouts
    def _branch_point(self, branch: str, along: float, lateral: float) -> tuple[np.ndarray, float]:
        junction = np.asarray(self.canal.junction, float)
        direction = np.asarray(self.canal.branch_ends[branch], float) - junction
        direction /= np.linalg.norm(direction)
        normal = np.array([-direction[1], direction[0]])
        heading = math.atan2(-direction[1], -direction[0])  # towards the junction
        return junction + along * direction + lateral * normal, heading

    def layout(self, seed: int) -> CanalLayout:
        """The starts, goals and global paths of one seed (module docstring)."""
        rng = np.random.default_rng([seed, 0])

        def place(branch, taken, clearance_to=()):
            for _ in range(200):
                p, heading = self._branch_point(branch, rng.uniform(*SLOTS[branch]), rng.uniform(-LATERAL, LATERAL))
                if all(np.linalg.norm(p - q) >= MIN_SEPARATION for q in taken) and all(
                        np.linalg.norm(p - q) >= GOAL_CLEARANCE for q in clearance_to):
                    return p, heading
            return None

        for _ in range(1000):  # a draw that cannot be placed is drawn again
            start_branches = list(BRANCHES) + [BRANCHES[rng.integers(len(BRANCHES))]]
            rng.shuffle(start_branches)
            goal_branches = [str(rng.choice([b for b in BRANCHES if b != sb])) for sb in start_branches]
            if max(goal_branches.count(b) for b in BRANCHES) > MAX_GOALS_PER_BRANCH:
                continue
            starts, headings, goals = [], [], []
            for b in start_branches:
                placed = place(b, starts)
                if placed is None:
                    break
                starts.append(placed[0])
                headings.append(placed[1] + rng.uniform(-START_HEADING, START_HEADING))
            for b in goal_branches:
                placed = place(b, goals, starts) if len(starts) == NUM_AGENTS else None
                if placed is None:
                    break
                goals.append(placed[0])
            if len(goals) == NUM_AGENTS:
                break
        else:
            raise RuntimeError(f"could not place {NUM_AGENTS} vessels (seed {seed})")
        x0 = np.zeros((NUM_AGENTS, roboat.STATE_DIM))
        x0[:, :2] = np.asarray(starts)
        x0[:, 2] = headings
        paths = np.stack([_pad(self.canal.global_path(s, g, PATH_SPACING), PATH_POINTS) for s, g in zip(starts, goals)])
        return CanalLayout(start=x0.reshape(-1).astype(np.float32), goals=np.asarray(goals),
                           paths=paths.astype(np.float32), branches=list(zip(start_branches, goal_branches)))

    # ------------------------------------------------------------------ recipes
    def uses_predictor(self, method: str) -> bool:
        return method == "biased" and self.learned

    def _ancillary_recipe(self, method: str) -> tuple:
        """Biased-IA-MPPI's ancillary controllers (none for IA-MPPI): the crossing's four, plus the
        learned one (tracking the predictor's trajectory) unless ``learned=False`` or the ablation;
        per-vessel for the two-stage sampler, joint for one joint stage (``vessel_base.ancillary_recipe``)."""
        if method not in ("biased", ABLATION):
            return ()
        return ancillary_recipe(self.stages, NUM_AGENTS, learned=self.uses_predictor(method), start=self.tracker_start,
                                slow_radius=self.cost_settings()[1].slow_radius)

    def free(self):
        """The goal step-back's test: p [2] -> True at least WALL_CLEARANCE m from land."""
        near = self.canal.clearance_mask(WALL_CLEARANCE)

        def free(p):
            return ~near(p)

        return free

    def obstacle(self):
        """The planners' static-obstacle term: p [2] -> 1.0 within WALL_CLEARANCE of land, else 0 (the
        distance field thresholded on a 0.1 m grid, ``CanalMap.clearance_mask``)."""
        near = self.canal.clearance_mask(WALL_CLEARANCE)

        def cost(p):
            return near(p).astype(p.dtype)

        return cost

    def _obstacle(self):
        """The static-obstacle term the planners get (``obstacle``)."""
        return self.obstacle()

    def describe(self, method: str, num_samples: int | None) -> dict:
        """The settings (method, K) runs with, read from its planner and the scenario's objects."""
        ctrl = self._controller(method, num_samples)
        return {
            "map": self.canal.name, "num_steps": self.num_steps, "dt": roboat.DT, **self.describe_planner(ctrl),
            "lookahead": self.lookahead,
            "slots": SLOTS, "lateral": LATERAL, "wall_clearance": WALL_CLEARANCE, "arrival_radius": ARRIVAL_RADIUS,
            **self.describe_costs(),
            "goal_step_back": "to the first free point", "coriolis": self.model.coriolis,
            "hull": [roboat.LENGTH, roboat.WIDTH],
            **({"predictor": _predictor_digest(self.predictor)} if self.uses_predictor(method) else {}),
        }

    # ------------------------------------------------------------------ episodes
    def chunk_fn(self, ctrl: Controller, method: str, record_plans: bool = False):
        """A jitted ``(carry, paths [A, P, 2]) -> (carry, outputs)`` running ``chunk`` closed-loop steps;
        carry = (controller states [A], joint state [A*6], held right of way [A, A], the last
        states [H, A*6] for the predictor)."""
        dyn = roboat.joint_dynamics(NUM_AGENTS, self.model)
        horizon = self.horizon
        lookahead = self.lookahead
        geometry = self.cost_settings()[1]
        unroll = self.plans_unrolled()
        free = self.free()
        if self.uses_predictor(method):
            from biased_mppi.predictors import trajectory

            predictor = trajectory.load_predictor(self.predictor)
            field = self.canal.distance_field

            def predict(history, x, paths):
                """[A (planner), A, T + 1, 2]: planner i's predictions, its own vessel along its route
                (which only it knows), the others from their observed motion and the map; every
                vessel's prediction sees the other vessels' current motion."""
                hist = history.reshape(history.shape[0], NUM_AGENTS, roboat.STATE_DIM)
                current = x.reshape(NUM_AGENTS, roboat.STATE_DIM)[:, :2]
                known = jnp.ones((NUM_AGENTS,), bool)
                others, present = trajectory.scene_neighbours(hist[-1])
                own = trajectory.predict_at_control_rate(predictor.predict(hist, field, paths, known, others, present),
                                                         current, horizon)
                seen = trajectory.predict_at_control_rate(predictor.predict(hist, field, None, None, others, present),
                                                          current, horizon)
                ego = jnp.eye(NUM_AGENTS, dtype=bool)[:, :, None, None]
                return jnp.where(ego, own[None], seen[None])
        else:
            predict = None

        def body(carry, _, paths):
            cstates, x, held, history = carry
            positions = x.reshape(NUM_AGENTS, roboat.STATE_DIM)[:, :2]
            goals = jax.vmap(local_goal, (0, 0, None))(paths, positions, lookahead)
            held = ia_mppi.hold_right_of_way(held, x, geometry)
            predicted = None if predict is None else predict(history, x, paths)
            u, cstates, infos, _ = ia_mppi.plan_all(ctrl, cstates, x, goals, geometry, priority=held,
                                                    predicted=predicted, free=free, unroll=unroll)
            x_next = dyn(x, u, None)
            history = jnp.concatenate([history[1:], x_next[None]])
            out = _ChunkOutputs(x_next, u, goals, infos.planned_states if record_plans else None,
                                own_predictions(predicted) if record_plans else None, held, infos.shares,
                                own_predictions(getattr(infos, "agent_shares", None)), infos.eta, infos.fallback)
            return (cstates, x_next, held, history), out

        def run(carry, paths):
            return jax.lax.scan(functools.partial(body, paths=paths), carry, None, length=self.chunk)

        return jax.jit(run)

    def history_length(self, method: str) -> int:
        if self.uses_predictor(method):
            from biased_mppi.predictors import trajectory

            return trajectory.HISTORY
        return 1

    def initial_carry(self, ctrl: Controller, method: str, seed: int, layout: CanalLayout):
        key = jax.random.key(seed)
        cstates = jax.vmap(lambda a: ctrl.init(jax.random.fold_in(key, 1 + a)))(jnp.arange(NUM_AGENTS))
        x = jnp.asarray(layout.start)
        history = jnp.tile(x[None], (self.history_length(method), 1))  # at rest before the start
        return (cstates, x, jnp.zeros((NUM_AGENTS, NUM_AGENTS), x.dtype), history)

    def episode_fn(self, method: str, num_samples: int, record_plans: bool = False):
        """(controller, ``run(seed) -> CanalRecord``); compiles once, reused for every seed
        (``record_plans``: keep every planner's plan and the learned predictions in the record)."""
        ctrl = self._controller(method, num_samples)
        own_names = tuple(getattr(ctrl, "agent_source_names", ()))
        chunk = self.chunk_fn(ctrl, method, record_plans)

        def run(seed: int):
            layout = self.layout(seed)
            carry = self.initial_carry(ctrl, method, seed, layout)
            recent = self.chunk + 1  # the last state before the chunk and the chunk's

            def finished(states):
                return self._finished(states[-recent:], states, layout.goals)

            states, out = run_in_chunks(chunk, carry, layout.start, self.num_steps, self.chunk, finished,
                                        jnp.asarray(layout.paths))
            return CanalRecord(**{**out._asdict(), "states": states}, layout=layout,
                               source_names=tuple(ctrl.source_names), own_source_names=own_names)

        return ctrl, run

    def step_seconds(self, method: str, num_samples: int, steps: int = 5) -> tuple[float, float]:
        """(Wall seconds of one closed-loop step (all four planners), timed after compiling; seconds
        compiling took)."""
        ctrl = self.controller(method, num_samples)
        fn = dataclasses.replace(self, chunk=steps).chunk_fn(ctrl, method)
        layout = self.layout(0)
        return time_chunk(fn, (self.initial_carry(ctrl, method, 0, layout), jnp.asarray(layout.paths)), steps)

    # ------------------------------------------------------------------ metrics
    def _finished(self, recent: np.ndarray, states: np.ndarray, goals: np.ndarray) -> bool:
        """All vessels arrived (over the whole record), or a collision among the ``recent`` states."""
        pose = poses(states)
        if not np.all(np.isfinite(pose)):
            return True
        dist = np.linalg.norm(pose[:, :, :2] - goals[None], axis=2)
        if np.all((dist < ARRIVAL_RADIUS).any(axis=0)):
            return True
        fine = interpolate_poses(poses(recent), SUBSTEPS)
        return bool(vessel_hits(fine).any() or wall_hits(self.canal, fine).any())

    def metrics(self, record: CanalRecord) -> dict:
        """The run's metrics (module docstring) from its joint states [N + 1, A*6], its layout's goals
        [A, 2] and branches, its fallbacks and its weight shares."""
        states = np.asarray(record.states, np.float64)
        goals = np.asarray(record.layout.goals, np.float64)
        fallbacks = int(np.asarray(record.fallback).sum())
        n = len(states) - 1
        pose = poses(states)
        finite, keep = finite_prefix(pose)
        pose, states = pose[:keep], states[:keep]
        fine = interpolate_poses(pose, SUBSTEPS)
        vessel_collision = bool(vessel_hits(fine).any())
        wall_collision = bool(wall_hits(self.canal, fine).any())
        collision = (not finite) or vessel_collision or wall_collision
        dist_goal = np.linalg.norm(pose[:, :, :2] - goals[None], axis=2)  # [N + 1, A]
        reached = (dist_goal < ARRIVAL_RADIUS).any(axis=0)
        arrived = bool(reached.all())
        if arrived:
            first = np.argmax(dist_goal < ARRIVAL_RADIUS, axis=0)
            time_to_arrival = float(first.max() * roboat.DT)
            distance = float(np.mean([path_length(pose[: first[a] + 1, a, :2]) for a in range(pose.shape[1])]))
        else:
            time_to_arrival = distance = math.nan
        head_on, give_way = self._rules(states)
        centres = jnp.asarray(pose[..., :2].reshape(-1, 2), jnp.float32)
        return {
            "success": bool(arrived and not collision),
            "deadlock": bool(not arrived and not collision and n >= self.num_steps),
            "collision": bool(collision),
            "vessel_collision": vessel_collision,
            "wall_collision": wall_collision,
            "head_on_violation": head_on,
            "give_way_violation": give_way,
            "rule_violation": bool(head_on or give_way),
            "arrived": arrived,
            "arrived_count": int(reached.sum()),
            "time_to_arrival": time_to_arrival,
            "distance_travelled": distance,
            "min_distance": min_pair_distance(fine),
            "min_wall_clearance": float(np.asarray(self.canal.distance_field(centres)).min()),
            "fallbacks": int(fallbacks),
            "steps": int(n),
            "branches": ["-".join(b) for b in record.layout.branches],
            "shares": _mean_shares(record.shares, record.source_names),
            "own_shares": _mean_shares(record.own_shares, record.own_source_names),
        }

    @staticmethod
    def _rules(states: np.ndarray) -> tuple[bool, bool]:
        """(head-on violation, give-way violation) over the run (module docstring)."""
        x = jnp.asarray(states, jnp.float32)
        a = states.shape[1] // roboat.STATE_DIM

        def step(held, xk):
            held = ia_mppi.hold_right_of_way(held, xk)
            vs = ia_mppi.split(xk, a)
            flags = jnp.stack([ia_mppi.head_on_flags(vs[i], vs[j]) for i in range(a) for j in range(a) if i != j])
            return held, (held, flags.any())

        _, (priority, head_on) = jax.lax.scan(step, jnp.zeros((a, a), jnp.float32), x[:-1])
        give_way = give_way_violations(states, np.asarray(priority))
        return bool(np.asarray(head_on).any()), bool(give_way.any())


def _mean_shares(shares, names) -> dict | None:
    """{source name: its weight share averaged over the steps and planners} of shares [N, A, P]; None
    stays None."""
    if shares is None:
        return None
    return dict(zip(names, np.asarray(shares, np.float64).mean(axis=(0, 1)).tolist()))


def own_predictions(predicted):
    """[A, ...]: each planner's entry for its own vessel, from per-planner ones [A, A, ...] (e.g. the
    predictions [A, A, T + 1, 2]; None stays None)."""
    if predicted is None:
        return None
    a = predicted.shape[0]
    return predicted[jnp.arange(a), jnp.arange(a)]


@functools.cache
def _predictor_digest(name: str) -> str:
    """The first 12 hex digits of the SHA-256 of the shipped predictor weights ``name`` (rows made with
    other weights say so)."""
    from biased_mppi.predictors import trajectory

    return trajectory.weights_digest(name)


def _pad(path: np.ndarray, points: int) -> np.ndarray:
    if len(path) > points:
        raise ValueError(f"a global path of {len(path)} points exceeds PATH_POINTS = {points}")
    return np.concatenate([path, np.repeat(path[-1:], points - len(path), axis=0)])

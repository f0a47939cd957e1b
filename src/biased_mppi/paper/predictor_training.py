"""The vessel-trajectory dataset, the training of ``trajectory.TrajectoryPredictor`` and its evaluation.

One command reproduces the shipped weights: ``biased-mppi train-predictor`` (``train``), which
regenerates the dataset from the seed, trains and evaluates, and writes
``biased_mppi/predictors/data/vessel_predictor.npz`` (weights + normalisation, ``default_output``)
and ``vessel_predictor.json`` beside it (recipe, seed, counts, times, losses, validation errors,
versions).

The dataset has two parts: tracker-driven single vessels (``DatasetConfig``; ``train``'s default
4000 trajectories) and our planners' canal episodes (``PlannerConfig``), every trajectory with its
route (the centre-line global path).

Tracker recipe (``DatasetConfig``, ``generate_trajectories``; single vessels, no interaction, our
Roboat ``WITHOUT_CORIOLIS`` in our canal stand-in ``maps.canal``, 10 Hz):
  route:     a start on the centre line of a random branch (west, east, south; between 2 m from its
             open end and 8 m from the junction) and a goal in another branch (probability 0.8) or
             in the same branch at least 15 m further on, either direction (0.2); the route is
             ``CanalMap.global_path`` between them (along the centre lines, via the junction).
  lane:      the route shifted to starboard (to the right of the direction of travel) by a lateral
             offset U(0.5, 2.5) m per trajectory, clamped wherever the channel narrows so that the
             lane keeps CLEARANCE = 1.5 m from the walls (the offset is capped by the half-width of
             the channel minus 1.5 m, taken as a minimum over +-8 m along the route and then smoothed
             over +-3 m; the walls' distance is ``CanalMap.signed_distance``, exact with shapely:
             ``lane_path``). Normals come from the route's direction over +-3 m, which rounds the
             junction's corners.
  behaviour: cruise speed U(0.8, 1.8) m/s, look-ahead U(3.5, 8) m, and stop-and-go: 0-2
             slow-downs per trajectory, each to U(0, 0.4) of the cruise speed for U(2, 8) s at a
             uniformly random time of the expected trip. At every step the local goal is
             ``maps.local_goal(lane, position, look-ahead)``, the velocity reference is
             ``ancillary.vessels.goal_reference`` towards it at the current speed (it slows down
             within 3 m of the final goal and stops there), tracked by the H-infinity tracker
             (``ancillary.hinf``), thrusts clipped to +-F_MAX.
  start:     on the lane's first point, heading along the lane +- U(0.4) rad, surge U(0, cruise) m/s,
             no sway or yaw rate.
  length:    DURATION_STEPS = 1200 steps (120 s) per trajectory, all vessels simulated at once
             (``simulate``: vmap over vessels, lax.scan over time).
  filter:    a trajectory is dropped if its hull centre ever comes closer than 0.5 m to land (the
             distance field); the count is reported (``dropped``).
  split:     trajectories (not windows) shuffled and split 85 / 15 into training / validation
             (``split_trajectories``).
  windows:   every WINDOW_STRIDE = 5 steps (0.5 s): the HISTORY = 11 states up to the current one,
             and the positions at the next N_OUT = 20 half-seconds (10 s) (``make_windows``).
             Windows whose horizon runs past the simulated 120 s are dropped (no padding); the
             simulation goes on after the vessel arrives (it holds position at the goal), and windows
             whose current state is more than 2 s after the arrival (first within 1 m of the goal)
             are dropped.
  feature:   the route given to the model is the centre-line global path (what a planner knows),
             not the lane.

Planner episodes (``PlannerConfig``, ``generate_planner_trajectories``; goal-directed, interacting
traffic): ``episodes`` = 40 canal episodes of
``scenarios.canal.CanalScenario(learned=False, costs="hulls", tracker_start="motion",
planners="unrolled").episode_fn(method, K = 200)`` (the settings of the Table I / II rerun),
alternating IA-MPPI ("ia-mppi") and Biased-IA-MPPI ("biased"), seeds 100000 + 10000 seed + i
(disjoint from the evaluation seeds 0..999). Only goal-directed episodes are kept: every vessel
arrived (within 1 m of its goal) and none came within 0.3 m of land or turned non-finite; the
others (deadlocks at the time limit, a vessel ashore) are skipped and counted, and seeds run on
until 40 are kept (at most 80 run). Each episode gives four vessel trajectories
(``CanalRecord.states``) with their routes (``CanalRecord.layout.paths``), goals and arrivals, and
every window of a vessel carries the other three vessels' current states (the neighbour features;
the tracker windows have none). Windows every 0.2 s
(``window_stride`` = 2), inside the record only (an episode stops when every vessel has arrived, at a
collision or at 120 s: no window runs past it), at most 2 s after the vessel's arrival. Split by
episode, 85 / 15.

Training (``TrainConfig``): the route is given on ``route_share`` = half of the training windows
(drawn at random once) and masked (zeros, flag 0) on the rest, so that one model serves both cases;
every mini-batch draws ``planner_share`` = 30 % of its windows from the planner windows and the rest
from the tracker windows (uniformly with replacement within each); inputs and outputs normalised
with the training windows' mean and standard deviation (floored at 1e-3); loss: mean squared error
of the normalised body-frame correction to constant velocity; optax adam with gradient clipping
(global norm 1) and a cosine-decayed learning rate (3e-3 -> 3e-5), 25000 steps of mini-batches of
1024 windows. Seeds: the integer ``seed`` gives ``jax.random.PRNGKey(seed)``, split by name into the
dataset, split, initialisation, training and route-mask keys; the same seed gives the same dataset
and the same weights on the same machine.

Evaluation (``evaluate``) on the held-out trajectories (tracker) and episodes (planner), separately,
with every route known and with every route unknown (and, on the planner data, with the route known
and the other vessels hidden, ``no_neighbours``: what the neighbour features are worth): ADE (mean
over windows and the 20 predicted points of the position error) and FDE (mean error at 10 s), in metres, for the model and for the
constant-velocity baseline (world velocity held), plus the mean error at 1, 2 and 5 s (``errors``),
and the mean speed over the 10 s (``mean_speed``: path length / 10 s, and ``net_speed``:
displacement at 10 s / 10 s) predicted vs true. The .json's ``evaluation`` holds all of it (read by
``reports.canal.predictor_table``); ``validation`` repeats the tracker data with the route unknown
(``model``), known (``model_route_known``) and constant velocity.

Rationale and measurements (the shipped weights' counts, losses and errors): docs/predictor.md.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from biased_mppi.ancillary import hinf, vessels
from biased_mppi.maps.canal import CanalMap, load_canal, local_goal, resample
from biased_mppi.models import roboat
from biased_mppi.predictors import trajectory as tp

__all__ = [
    "CLEARANCE",
    "DURATION_STEPS",
    "MAX_PATH_POINTS",
    "WINDOW_STRIDE",
    "DatasetConfig",
    "PlannerConfig",
    "TrainConfig",
    "Trajectories",
    "Windows",
    "default_output",
    "errors",
    "evaluate",
    "generate_planner_trajectories",
    "generate_trajectories",
    "lane_path",
    "make_windows",
    "mean_speed",
    "resolve_output",
    "sample_routes",
    "simulate",
    "split_trajectories",
    "train",
    "window_features",
]

DURATION_STEPS = 1200  # 120 s at 10 Hz
WINDOW_STRIDE = 5  # steps between windows (0.5 s)
CLEARANCE = 1.5  # m, lane to walls
MAX_PATH_POINTS = 400  # lanes are padded to this many points (200 m at 0.5 m)
STEPS_PER_OUT = round(tp.OUT_DT / roboat.DT)  # 5


class DatasetConfig(NamedTuple):
    """The dataset recipe (module docstring). Ranges are (low, high) of uniform draws."""

    duration_steps: int = DURATION_STEPS
    speed: tuple = (0.8, 1.8)  # m/s cruise speed
    offset: tuple = (0.5, 2.5)  # m to starboard of the centre line
    clearance: float = CLEARANCE  # m, lane to walls
    lookahead: tuple = (3.5, 8.0)  # m
    heading_noise: float = 0.4  # rad, initial heading about the lane direction
    max_stops: int = 2  # slow-downs per trajectory: uniform integer in 0..max_stops
    stop_seconds: tuple = (2.0, 8.0)
    stop_factor: tuple = (0.0, 0.4)  # fraction of the cruise speed during a slow-down
    same_branch: float = 0.2  # probability that the goal is in the start's branch
    min_water: float = 0.5  # m, a trajectory closer to land than this is dropped
    spacing: float = 0.5  # m between lane points
    window_stride: int = WINDOW_STRIDE
    after_arrival_s: float = 2.0  # s of windows kept after the arrival
    arrival_radius: float = 1.0  # m
    validation: float = 0.15  # fraction of the trajectories


class PlannerConfig(NamedTuple):
    """The planner-episode part of the dataset (module docstring)."""

    episodes: int = 40  # goal-directed episodes kept
    methods: tuple = ("ia-mppi", "biased")  # alternated, episode i uses methods[i % len]
    num_samples: int = 200  # K
    costs: str = "hulls"  # the scenario settings of the episodes: the Table I / II rerun's
    tracker_start: str = "motion"
    planners: str = "unrolled"
    goal_directed: bool = True  # keep only episodes in which every vessel arrived (no deadlock, no collision)
    max_tries: int = 2  # at most max_tries * episodes episodes are run
    seed_base: int = 100000  # episode seeds: seed_base + seed_stride * seed + i (disjoint from 0..999)
    seed_stride: int = 10000
    min_water: float = 0.3  # m: a vessel's trajectory is cut before its centre first comes this close to land
    arrival_radius: float = 1.0  # m (the canal's ARRIVAL_RADIUS)
    window_stride: int = 2  # steps between windows (0.2 s)
    validation: float = 0.15  # fraction of the episodes


class TrainConfig(NamedTuple):
    """Optimisation settings (module docstring)."""

    steps: int = 25000
    batch_size: int = 1024
    learning_rate: float = 3e-3
    final_learning_rate: float = 3e-5
    clip_norm: float = 1.0
    chunk: int = 250  # steps per compiled scan (progress reports in between)
    route_share: float = 0.5  # fraction of the training windows that are given their route
    planner_share: float = 0.3  # fraction of every mini-batch drawn from the planner windows


class Routes(NamedTuple):
    """Sampled routes of N vessels (NumPy): initial states [N, 6], lanes [N, P, 2] (padded with the
    last point), lane lengths [N] (points), goals [N, 2], cruise speeds [N], look-aheads [N],
    speed factors [N, T] (stop-and-go), offsets [N] (requested), minimum lane clearance [N] (m),
    centre-line global paths [N, P, 2] (the route a planner knows; padded with the last point)."""

    initial: np.ndarray
    lanes: np.ndarray
    lane_points: np.ndarray
    goals: np.ndarray
    speeds: np.ndarray
    lookaheads: np.ndarray
    factors: np.ndarray
    offsets: np.ndarray
    lane_clearance: np.ndarray
    centre: np.ndarray


class Trajectories(NamedTuple):
    """Simulated vessels that stayed in water: states [N, T + 1, 6] (row 0 initial), goals [N, 2],
    arrival [N] (first step within the arrival radius of the goal, T + 1 if never), dropped: how many
    simulated trajectories were filtered out; routes [N, P, 2] the centre-line global paths (padded
    with the last point) or None; length [N] the valid states per row (rows are padded with their
    last valid state beyond; None: all T + 1); group [N] the unit of the training/validation split
    (the planner episode; None: every row its own)."""

    states: np.ndarray
    goals: np.ndarray
    arrival: np.ndarray
    dropped: int
    routes: np.ndarray | None = None
    length: np.ndarray | None = None
    group: np.ndarray | None = None
    skipped: int = 0  # planner episodes run but not kept (not goal-directed)


class Windows(NamedTuple):
    """history [H, W, 6] (oldest first), future [W, N_OUT, 2] (world positions at t_k), index [W]
    (the trajectory row of each window, for its route), others [W, M, 6] the current states of the
    other vessels of the same ``group`` (planner episodes; M = 0 for single vessels), present [W, M]
    which of them are real (a slot is padding beyond a smaller group or a trajectory cut short)."""

    history: np.ndarray
    future: np.ndarray
    index: np.ndarray | None = None
    others: np.ndarray | None = None
    present: np.ndarray | None = None


def _pad(path: np.ndarray, points: int) -> np.ndarray:
    """path [n, 2] padded with its last point to [points, 2]."""
    if len(path) > points:
        raise ValueError(f"a path of {len(path)} points exceeds {points}")
    return np.concatenate([path, np.repeat(path[-1:], points - len(path), axis=0)])


def _branches(canal: CanalMap) -> dict:
    """name -> (end [2], junction [2]) of every branch's centre line."""
    j = np.asarray(canal.junction, float)
    return {k: (np.asarray(v, float), j) for k, v in canal.branch_ends.items()}


def _along(end, junction, s):
    d = junction - end
    return end + s * d / np.linalg.norm(d)


def lane_path(canal: CanalMap, start, goal, offset: float, clearance: float = CLEARANCE,
              spacing: float = 0.5) -> np.ndarray:
    """The starboard lane [P, 2] from ``start`` to ``goal`` (centre-line points): the global path
    shifted right of the direction of travel by ``offset`` m, clamped to keep ``clearance`` from the
    walls (module docstring)."""
    centre = canal.global_path(start, goal, spacing)
    n = len(centre)
    k = max(1, round(3.0 / spacing))
    idx = np.arange(n)
    d = centre[np.minimum(idx + k, n - 1)] - centre[np.maximum(idx - k, 0)]
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    right = np.column_stack([d[:, 1], -d[:, 0]])
    allowed = canal.signed_distance(centre) - clearance
    w = round(8.0 / spacing)
    allowed = np.array([allowed[max(0, i - w): i + w + 1].min() for i in range(n)])
    o = np.clip(np.minimum(offset, allowed), 0.0, None)
    m = round(3.0 / spacing)
    padded = np.pad(o, m, mode="edge")
    o = np.convolve(padded, np.ones(2 * m + 1) / (2 * m + 1), mode="valid")
    return resample(centre + o[:, None] * right, spacing)


def sample_routes(rng: np.random.Generator, count: int, config: DatasetConfig | None = None,
                  canal: CanalMap | None = None) -> Routes:
    """Draw ``count`` routes, lanes, behaviours and initial states (module docstring)."""
    config = config or DatasetConfig()
    canal = canal or load_canal()
    branches = _branches(canal)
    names = sorted(branches)
    t_count = config.duration_steps
    out = {k: [] for k in Routes._fields}
    for _ in range(count):
        b0 = names[rng.integers(len(names))]
        end0, j = branches[b0]
        length0 = np.linalg.norm(j - end0)
        if rng.random() < config.same_branch:
            while True:
                s0, s1 = rng.uniform(2.0, length0 - 8.0, size=2)
                if abs(s1 - s0) >= 15.0:
                    break
            start, goal = _along(end0, j, s0), _along(end0, j, s1)
        else:
            b1 = [b for b in names if b != b0][rng.integers(len(names) - 1)]
            end1, _ = branches[b1]
            start = _along(end0, j, rng.uniform(2.0, length0 - 8.0))
            goal = _along(end1, j, rng.uniform(2.0, np.linalg.norm(j - end1) - 8.0))
        offset = rng.uniform(*config.offset)
        centre = canal.global_path(start, goal, config.spacing)
        lane = lane_path(canal, start, goal, offset, config.clearance, config.spacing)
        if len(lane) > MAX_PATH_POINTS:
            raise ValueError(f"lane of {len(lane)} points exceeds MAX_PATH_POINTS = {MAX_PATH_POINTS}")
        speed = rng.uniform(*config.speed)
        tangent = lane[min(len(lane) - 1, 4)] - lane[0]
        psi = np.arctan2(tangent[1], tangent[0]) + rng.uniform(-config.heading_noise, config.heading_noise)
        factors = np.ones(t_count, np.float32)
        trip = min(t_count * roboat.DT, len(lane) * config.spacing / speed)
        for _ in range(rng.integers(config.max_stops + 1)):
            t0 = rng.uniform(0.0, trip)
            duration = rng.uniform(*config.stop_seconds)
            lo, hi = int(t0 / roboat.DT), int((t0 + duration) / roboat.DT)
            factors[lo:hi] = np.minimum(factors[lo:hi], rng.uniform(*config.stop_factor))
        out["initial"].append([lane[0, 0], lane[0, 1], psi, rng.uniform(0.0, speed), 0.0, 0.0])
        out["lanes"].append(np.concatenate([lane, np.repeat(lane[-1:], MAX_PATH_POINTS - len(lane), axis=0)]))
        out["lane_points"].append(len(lane))
        out["goals"].append(lane[-1])
        out["speeds"].append(speed)
        out["lookaheads"].append(rng.uniform(*config.lookahead))
        out["factors"].append(factors)
        out["offsets"].append(offset)
        out["lane_clearance"].append(canal.signed_distance(lane).min())
        out["centre"].append(_pad(centre, MAX_PATH_POINTS))
    return Routes(*(np.asarray(out[k], np.int32 if k == "lane_points" else np.float32) for k in Routes._fields))


@jax.jit
def _rollout(initial, lanes, speeds, lookaheads, factors):
    """states [N, T + 1, 6] of the closed loop (module docstring); factors [N, T]."""
    tracker = hinf.synthesize()
    params = roboat.WITHOUT_CORIOLIS
    step = jax.vmap(lambda s, f: roboat.step(s, f, params))
    goal = jax.vmap(local_goal)

    def body(carry, factor):
        s, xc = carry
        ref = vessels.goal_reference(s.reshape(-1), goal(lanes, s[:, :2], lookaheads), speed=(speeds * factor)[:, None])
        thrust, xc = hinf.tracker_update(tracker, xc, ref - s[:, 3:])
        s = step(s, jnp.clip(thrust, -roboat.F_MAX, roboat.F_MAX))
        return (s, xc), s

    xc0 = jnp.zeros((initial.shape[0], tracker.order), jnp.float32)
    _, states = jax.lax.scan(body, (initial, xc0), factors.T)
    return jnp.concatenate([initial[:, None], states.transpose(1, 0, 2)], axis=1)


def simulate(routes: Routes) -> np.ndarray:
    """Simulate the routes: states [N, T + 1, 6] (float32)."""
    args = (routes.initial, routes.lanes, routes.speeds, routes.lookaheads, routes.factors)
    return np.asarray(_rollout(*(jnp.asarray(a, jnp.float32) for a in args)))


def _numpy_rng(key) -> np.random.Generator:
    return np.random.default_rng(np.asarray(jax.random.randint(key, (4,), 0, 2**31 - 1)).tolist())


def generate_trajectories(key, count: int, config: DatasetConfig | None = None,
                          canal: CanalMap | None = None) -> Trajectories:
    """Sample ``count`` routes with ``key``, simulate them, drop those that come too close to land."""
    config = config or DatasetConfig()
    canal = canal or load_canal()
    routes = sample_routes(_numpy_rng(key), count, config, canal)
    states = simulate(routes)
    clearance = np.asarray(canal.distance_field(jnp.asarray(states[..., :2]))).min(axis=1)
    keep = np.isfinite(states).all(axis=(1, 2)) & (clearance >= config.min_water)
    dist = np.linalg.norm(states[..., :2] - routes.goals[:, None], axis=-1)
    near = dist < config.arrival_radius
    arrival = np.where(near.any(axis=1), near.argmax(axis=1), states.shape[1])
    n = int(keep.sum())
    return Trajectories(states[keep], routes.goals[keep], arrival[keep].astype(np.int32), int((~keep).sum()),
                        routes.centre[keep], np.full(n, states.shape[1], np.int32), np.arange(n, dtype=np.int32))


def _episode_runners(config: PlannerConfig) -> dict:
    """method -> the canal scenario's ``run(seed) -> CanalRecord`` (compiled once)."""
    from biased_mppi.paper.scenarios.canal import CanalScenario

    scenario = CanalScenario(learned=False, costs=config.costs, tracker_start=config.tracker_start,
                             planners=config.planners)
    return {m: scenario.episode_fn(m, config.num_samples)[1] for m in config.methods}


def generate_planner_trajectories(episodes: int, config: PlannerConfig | None = None, seed: int = 0,
                                  canal: CanalMap | None = None,
                                  progress: Callable[[str, int, int, dict], None] | None = None) -> Trajectories:
    """Run canal episodes of our planners (module docstring) until ``episodes`` are kept (with
    ``goal_directed``: those in which every vessel arrived; at most ``max_tries * episodes`` run) and
    return their vessels' trajectories (4 per episode, padded with the last state to the scenario's
    NUM_STEPS + 1; ``length`` says how many are real), routes (``CanalLayout.paths``), goals, arrivals,
    episodes (``group``) and how many episodes were not kept (``skipped``)."""
    from biased_mppi.paper.scenarios.canal import NUM_AGENTS, NUM_STEPS, PATH_POINTS

    config = config or PlannerConfig()
    canal = canal or load_canal()
    report = progress or (lambda *args: None)
    total = NUM_STEPS + 1
    out = {k: [] for k in ("states", "goals", "arrival", "routes", "length", "group", "method", "seed")}
    if episodes <= 0:
        return Trajectories(np.zeros((0, total, roboat.STATE_DIM), np.float32), np.zeros((0, 2), np.float32),
                            np.zeros(0, np.int32), 0, np.zeros((0, PATH_POINTS, 2), np.float32),
                            np.zeros(0, np.int32), np.zeros(0, np.int32))
    runners = _episode_runners(config)
    dropped = skipped = kept = 0
    for i in range(max(1, int(config.max_tries)) * episodes):
        if kept == episodes:
            break
        method = config.methods[i % len(config.methods)]
        episode_seed = config.seed_base + config.seed_stride * seed + i
        record = runners[method](episode_seed)
        layout = record.layout
        states = np.asarray(record.states, np.float32).reshape(len(record.states), NUM_AGENTS, roboat.STATE_DIM)
        clearance = np.asarray(canal.distance_field(jnp.asarray(states[..., :2])))  # [N + 1, A]
        bad = ~np.isfinite(states).all(axis=-1) | ~(clearance >= config.min_water)
        reached = np.linalg.norm(states[..., :2] - np.asarray(layout.goals)[None], axis=-1) < config.arrival_radius
        if config.goal_directed and not (reached.any(axis=0).all() and not bad.any()):
            skipped += 1
            report("planner episodes", kept, episodes, {"method": method, "seed": episode_seed, "kept": False})
            continue
        kept += 1
        for a in range(NUM_AGENTS):
            length = int(np.argmax(bad[:, a])) if bad[:, a].any() else len(states)
            dropped += int(length < len(states))
            traj = states[:length, a]
            near = np.linalg.norm(traj[:, :2] - layout.goals[a], axis=-1) < config.arrival_radius
            out["states"].append(np.concatenate([traj, np.repeat(traj[-1:], total - length, axis=0)]))
            out["goals"].append(layout.goals[a])
            out["arrival"].append(int(np.argmax(near)) if near.any() else total)
            out["routes"].append(layout.paths[a])
            out["length"].append(length)
            out["group"].append(i)
        report("planner episodes", kept, episodes, {"method": method, "seed": episode_seed, "steps": len(states) - 1,
                                                    "kept": True})
    return Trajectories(np.asarray(out["states"], np.float32).reshape(-1, total, roboat.STATE_DIM),
                        np.asarray(out["goals"], np.float32).reshape(-1, 2),
                        np.asarray(out["arrival"], np.int32), dropped,
                        np.asarray(out["routes"], np.float32).reshape(-1, PATH_POINTS, 2),
                        np.asarray(out["length"], np.int32), np.asarray(out["group"], np.int32), skipped)


def make_windows(trajs: Trajectories, config: DatasetConfig | None = None, stride: int | None = None) -> Windows:
    """Cut the trajectories into windows (module docstring): every ``stride`` steps (default the
    config's), full history and horizon inside each row's ``length`` (no padding), current state at
    most ``after_arrival_s`` after the arrival; with each window, the current states of the other
    rows of its ``group`` (present while inside their own ``length``)."""
    config = config or DatasetConfig()
    stride = config.window_stride if stride is None else int(stride)
    h, span = tp.HISTORY, STEPS_PER_OUT * tp.N_OUT
    total = trajs.states.shape[1]
    lengths = np.full(len(trajs.states), total) if trajs.length is None else np.asarray(trajs.length)
    current = np.arange(h - 1, total - span, stride)
    after = round(config.after_arrival_s / roboat.DT)
    rows, cols = [], []
    for n, (arrival, length) in enumerate(zip(trajs.arrival, lengths)):
        c = current[(current <= arrival + after) & (current + span <= length - 1)]
        rows.append(np.full(len(c), n))
        cols.append(c)
    rows = np.concatenate(rows).astype(np.int64) if rows else np.zeros(0, np.int64)
    cols = np.concatenate(cols).astype(np.int64) if cols else np.zeros(0, np.int64)
    history = trajs.states[rows[None, :], cols[None, :] + np.arange(-h + 1, 1)[:, None]]  # [H, W, 6]
    future = trajs.states[rows[:, None], cols[:, None] + STEPS_PER_OUT * np.arange(1, tp.N_OUT + 1)][..., :2]
    mates = _group_mates(trajs)  # [N, M]
    other_rows = mates[rows]  # [W, M], -1: no one
    present = (other_rows >= 0) & (cols[:, None] < lengths[other_rows.clip(min=0)])
    others = trajs.states[other_rows.clip(min=0), cols[:, None]] * present[..., None]
    return Windows(history.astype(np.float32), future.astype(np.float32), rows.astype(np.int32),
                   others.astype(np.float32), present)


def _group_mates(trajs: Trajectories) -> np.ndarray:
    """[N, M] int: for every row the other rows of its ``group`` (-1 padded; M = 0 without groups)."""
    n = len(trajs.states)
    if trajs.group is None:
        return np.zeros((n, 0), np.int64)
    group = np.asarray(trajs.group)
    lists = [np.flatnonzero((group == group[i]) & (np.arange(n) != i)) for i in range(n)]
    m = max((len(x) for x in lists), default=0)
    return np.asarray([np.pad(x, (0, m - len(x)), constant_values=-1) for x in lists], np.int64).reshape(n, m)


def _pick(trajs: Trajectories, idx) -> Trajectories:
    opt = lambda a: None if a is None else a[idx]
    return Trajectories(trajs.states[idx], trajs.goals[idx], trajs.arrival[idx], 0, opt(trajs.routes),
                        opt(trajs.length), opt(trajs.group), trajs.skipped)


def split_trajectories(key, trajs: Trajectories, validation: float) -> tuple[Trajectories, Trajectories]:
    """A random (training, validation) split of the trajectories, by ``group`` (the planner episode)
    where given, else by trajectory."""
    n = trajs.states.shape[0]
    group = np.arange(n) if trajs.group is None else np.asarray(trajs.group)
    names = np.unique(group)
    perm = names[np.asarray(jax.random.permutation(key, len(names)))] if len(names) else names
    n_val = max(1, round(validation * len(names))) if len(names) > 1 else 0
    val = np.isin(group, perm[:n_val])
    return _pick(trajs, np.flatnonzero(~val)), _pick(trajs, np.flatnonzero(val))


def _to_body(points, state):
    """World points [W, N, 2] -> the body frame of state [W, 6]."""
    c, s = jnp.cos(state[:, 2]), jnp.sin(state[:, 2])
    d = points - state[:, None, :2]
    return jnp.stack([c[:, None] * d[..., 0] + s[:, None] * d[..., 1],
                      -s[:, None] * d[..., 0] + c[:, None] * d[..., 1]], axis=-1)


FEATURE_BATCH = 8192  # windows per compiled feature evaluation
_FEATURE_FNS: dict = {}  # id(field) -> (field, the jitted features), the last field only


def window_features(windows: Windows, routes, known, field) -> np.ndarray:
    """features [W, FEATURE_DIM] of the windows, with route rows ``routes[windows.index]`` ([N, P, 2],
    or None: no routes) where known [W] bool and the windows' other vessels (``Windows.others``);
    in batches of FEATURE_BATCH (one compiled shape)."""
    w = windows.history.shape[1]
    if w == 0:
        return np.zeros((0, tp.FEATURE_DIM), np.float32)
    key = id(field)
    if key not in _FEATURE_FNS:
        _FEATURE_FNS.clear()
        _FEATURE_FNS[key] = (field, jax.jit(lambda h, r, k, o, p: tp.features(h, field, r, k, o, p)))
    fn = _FEATURE_FNS[key][1]
    known = np.broadcast_to(np.asarray(known, bool), (w,))
    batch = FEATURE_BATCH if w >= FEATURE_BATCH else max(256, 1 << (w - 1).bit_length())
    out = []
    for lo in range(0, w, batch):
        sl = np.arange(lo, lo + batch).clip(max=w - 1)  # the last batch padded with its last window
        r = None if routes is None else jnp.asarray(routes[windows.index[sl]])
        o, p = (None, None) if windows.others is None else (jnp.asarray(windows.others[sl]),
                                                            jnp.asarray(windows.present[sl]))
        out.append(np.asarray(fn(jnp.asarray(windows.history[:, sl]), r, jnp.asarray(known[sl]), o, p))[: w - lo])
    return np.concatenate(out)


def _targets(windows: Windows) -> np.ndarray:
    """The correction targets [W, OUTPUT_DIM]: the true future in the body frame minus constant velocity."""
    if windows.history.shape[1] == 0:
        return np.zeros((0, tp.OUTPUT_DIM), np.float32)
    hist = jnp.asarray(windows.history)
    body = _to_body(jnp.asarray(windows.future), hist[-1])
    return np.asarray((body - tp.constant_velocity_body(hist)).reshape(body.shape[0], tp.OUTPUT_DIM))


def _inputs_targets(windows: Windows, field, routes=None, known=False):
    """(features [W, FEATURE_DIM], correction targets [W, OUTPUT_DIM]) of the windows."""
    return window_features(windows, routes, known, field), _targets(windows)


def errors(predicted, future) -> dict:
    """ADE, FDE and the mean error at 1, 2 and 5 s [m] of predicted vs true world positions
    [W, N_OUT, 2]."""
    e = np.linalg.norm(np.asarray(predicted, np.float64) - np.asarray(future, np.float64), axis=-1)
    at = {f"error_{t:g}s": float(e[:, round(t / tp.OUT_DT) - 1].mean()) for t in (1.0, 2.0, 5.0)}
    return {"ade": float(e.mean()), "fde": float(e[:, -1].mean()), **at}


def mean_speed(points, current) -> float:
    """The mean speed [m/s] over the horizon of positions points [W, N_OUT, 2] starting from current
    [W, 2] (path length / HORIZON_S, averaged over the windows)."""
    pts = np.concatenate([np.asarray(current, np.float64)[:, None], np.asarray(points, np.float64)], axis=1)
    return float(np.linalg.norm(np.diff(pts, axis=1), axis=-1).sum(axis=1).mean() / tp.HORIZON_S)


def net_speed(points, current) -> float:
    """The mean net speed [m/s]: |position at 10 s - current| / HORIZON_S, averaged over the windows."""
    d = np.asarray(points, np.float64)[:, -1] - np.asarray(current, np.float64)
    return float(np.linalg.norm(d, axis=-1).mean() / tp.HORIZON_S)


def evaluate(predictor: tp.TrajectoryPredictor, windows: Windows, routes, field) -> dict:
    """Errors (``errors``) of the predictor with the route known and unknown and of constant velocity,
    and the mean speeds (``mean_speed``, ``net_speed``) predicted and true, on the windows (route rows
    ``routes[windows.index]``)."""
    if windows.history.shape[1] == 0:
        return {}
    hist = jnp.asarray(windows.history)
    cur = hist[-1]
    cv_body = tp.constant_velocity_body(hist)
    out, speeds = {}, {"true": mean_speed(windows.future, cur[:, :2])}
    net = {"true": net_speed(windows.future, cur[:, :2])}
    for name, known in (("route_known", True), ("route_unknown", False)):
        feats = jnp.asarray(window_features(windows, routes, known, field))
        pred = tp.to_world(cv_body + predictor.correction(feats), cur)
        out[name] = errors(pred, windows.future)
        speeds[name] = mean_speed(pred, cur[:, :2])
        net[name] = net_speed(pred, cur[:, :2])
    if windows.others is not None and windows.others.shape[1] > 0:  # what the other vessels' states are worth
        hidden = windows._replace(present=np.zeros_like(windows.present))
        feats = jnp.asarray(window_features(hidden, routes, True, field))
        pred = tp.to_world(cv_body + predictor.correction(feats), cur)
        out["no_neighbours"] = errors(pred, windows.future)
        speeds["no_neighbours"] = mean_speed(pred, cur[:, :2])
        net["no_neighbours"] = net_speed(pred, cur[:, :2])
    cv = tp.constant_velocity(hist)
    out["constant_velocity"] = errors(cv, windows.future)
    speeds["constant_velocity"] = mean_speed(cv, cur[:, :2])
    net["constant_velocity"] = net_speed(cv, cur[:, :2])
    return {**out, "mean_speed": speeds, "net_speed": net, "windows": int(hist.shape[1])}


def default_output() -> Path:
    """The shipped weights' path in the source tree (``biased_mppi/predictors/data``)."""
    return Path(__file__).resolve().parent / "data" / tp.DEFAULT_WEIGHTS


def resolve_output(out: Path | None) -> Path:
    """Where ``train(out)`` writes its .npz: ``out`` if it ends in .npz, else ``out``/vessel_predictor.npz;
    default the shipped weights."""
    if out is None:
        return default_output()
    out = Path(out)
    return out if out.suffix == ".npz" else out / tp.DEFAULT_WEIGHTS


def _make_chunk(optimiser, batch_size: int, first: int, second: int, second_share: float):
    """The compiled training chunk: mini-batches drawn uniformly with replacement, round(second_share
    batch_size) of them from the last ``second`` rows (the planner windows), the rest from the first
    ``first`` rows (the tracker windows); all from the first pool if it is the only one."""
    n_second = round(second_share * batch_size) if second > 0 and first > 0 else (batch_size if first == 0 else 0)
    n_first = batch_size - n_second

    def loss_fn(params, xb, yb):
        return jnp.mean((tp.mlp_apply(params, xb) - yb) ** 2)

    @jax.jit
    def chunk(params, opt_state, x, y, keys):
        def body(carry, key):
            params, opt_state = carry
            k1, k2 = jax.random.split(key)
            idx = jnp.concatenate([jax.random.randint(k1, (n_first,), 0, max(first, 1)),
                                   first + jax.random.randint(k2, (n_second,), 0, max(second, 1))])
            loss, grads = jax.value_and_grad(loss_fn)(params, x[idx], y[idx])
            updates, opt_state = optimiser.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), loss

        (params, opt_state), losses = jax.lax.scan(body, (params, opt_state), keys)
        return params, opt_state, jnp.mean(losses)

    return chunk, jax.jit(loss_fn)


def _masked(key, count: int, share: float) -> np.ndarray:
    """[count] bool: the windows whose route is given (probability ``share``)."""
    return np.asarray(jax.random.uniform(key, (count,)) < share)


def train(out: Path | None = None, *, trajectories: int = 4000, planner_episodes: int | None = None,
          steps: int = 25000, seed: int = 0, dataset: DatasetConfig | None = None,
          planner: PlannerConfig | None = None, config: TrainConfig | None = None,
          progress: Callable[[str, int, int, dict], None] | None = None,
          planner_trajectories: Trajectories | None = None) -> dict:
    """Generate the dataset, train, evaluate on the validation split, write ``out`` (an .npz file, or
    a folder that receives ``vessel_predictor.npz``; default: the shipped weights) and the .json
    metadata beside it. ``planner_episodes`` (default ``planner.episodes``; 0: none) canal episodes
    of our planners join the tracker's ``trajectories`` (``planner_trajectories``: already generated
    ones instead, from ``generate_planner_trajectories(..., seed=seed)``). ``progress(stage, done,
    total, info)`` is called as it goes (stages "dataset", "planner episodes", "training",
    "evaluation"). Returns the metadata."""
    config = (config or TrainConfig())._replace(steps=int(steps))
    dataset = dataset or DatasetConfig()
    planner = planner or PlannerConfig()
    if planner_episodes is not None:
        planner = planner._replace(episodes=int(planner_episodes))
    report = progress or (lambda *args: None)
    key = jax.random.PRNGKey(seed)
    k_data, k_split, k_init, k_train = jax.random.split(key, 4)
    k_psplit, k_mask, k_pmask, k_vmask = jax.random.split(jax.random.fold_in(key, 1), 4)
    canal = load_canal()
    field = canal.distance_field

    t0 = time.perf_counter()
    report("dataset", 0, 1, {})
    trajs = generate_trajectories(k_data, trajectories, dataset, canal)
    train_trajs, val_trajs = split_trajectories(k_split, trajs, dataset.validation)
    train_windows, val_windows = make_windows(train_trajs, dataset), make_windows(val_trajs, dataset)
    x_t, y_t = _inputs_targets(train_windows, field, train_trajs.routes,
                               _masked(k_mask, len(train_windows.future), config.route_share))
    tracker_s = time.perf_counter() - t0
    report("dataset", 1, 1, {"windows": len(x_t)})

    t0 = time.perf_counter()
    ptrajs = planner_trajectories
    if ptrajs is None:
        ptrajs = generate_planner_trajectories(planner.episodes, planner, seed, canal, progress)
    planner_s = time.perf_counter() - t0
    ptrain, pval = split_trajectories(k_psplit, ptrajs, planner.validation)
    ptrain_windows = make_windows(ptrain, dataset, planner.window_stride)
    pval_windows = make_windows(pval, dataset, planner.window_stride)
    x_p, y_p = _inputs_targets(ptrain_windows, field, ptrain.routes,
                               _masked(k_pmask, len(ptrain_windows.future), config.route_share))
    x, y = np.concatenate([x_t, x_p]), np.concatenate([y_t, y_p])
    # The validation loss (progress only): the same share of routes given.
    val_parts = [(val_windows, val_trajs.routes), (pval_windows, pval.routes)]
    x_val = np.concatenate([window_features(w, r, _masked(jax.random.fold_in(k_vmask, i), len(w.future),
                                                          config.route_share), field)
                            for i, (w, r) in enumerate(val_parts)])
    y_val = np.concatenate([_targets(w) for w, _ in val_parts])

    x_mean, x_std = x.mean(0), np.maximum(x.std(0), 1e-3)
    y_mean, y_std = y.mean(0), np.maximum(y.std(0), 1e-3)
    xn, yn = jnp.asarray((x - x_mean) / x_std), jnp.asarray((y - y_mean) / y_std)
    xn_val, yn_val = jnp.asarray((x_val - x_mean) / x_std), jnp.asarray((y_val - y_mean) / y_std)

    schedule = optax.cosine_decay_schedule(config.learning_rate, config.steps,
                                           alpha=config.final_learning_rate / config.learning_rate)
    optimiser = optax.chain(optax.clip_by_global_norm(config.clip_norm), optax.adam(schedule))
    params = tp.mlp_init(k_init)
    opt_state = optimiser.init(params)
    chunk, loss_fn = _make_chunk(optimiser, config.batch_size, len(x_t), len(x_p), config.planner_share)
    keys = jax.random.split(k_train, config.steps)
    history = [{"step": 0, "train": float(loss_fn(params, xn, yn)), "validation": float(loss_fn(params, xn_val, yn_val))}]
    t1 = time.perf_counter()
    done = 0
    while done < config.steps:
        n = min(config.chunk, config.steps - done)
        params, opt_state, loss = chunk(params, opt_state, xn, yn, keys[done:done + n])
        done += n
        row = {"step": done, "train": float(loss), "validation": float(loss_fn(params, xn_val, yn_val))}
        history.append(row)
        report("training", done, config.steps, row)
    training_s = time.perf_counter() - t1

    report("evaluation", 0, 1, {})
    predictor = tp.TrajectoryPredictor(params, *(jnp.asarray(a, jnp.float32) for a in (x_mean, x_std, y_mean, y_std)))
    evaluation = {"tracker": evaluate(predictor, val_windows, val_trajs.routes, field),
                  "planner": evaluate(predictor, pval_windows, pval.routes, field)}
    tracker_eval = evaluation["tracker"]
    validation = {"model": tracker_eval["route_unknown"], "model_route_known": tracker_eval["route_known"],
                  "constant_velocity": tracker_eval["constant_velocity"]}
    report("evaluation", 1, 1, evaluation)

    path = resolve_output(out)
    tp.save_predictor(predictor, path)
    meta = {
        "model": "vessel trajectory predictor (biased_mppi.predictors.trajectory)",
        "format_version": tp.FORMAT_VERSION,
        "history": tp.HISTORY, "horizon_s": tp.HORIZON_S, "out_dt": tp.OUT_DT, "n_out": tp.N_OUT,
        "features": {"dim": tp.FEATURE_DIM, "fan_ranges_m": list(tp.FAN_RANGES),
                     "fan_bearings_deg": list(tp.FAN_BEARINGS), "field_clip_m": list(tp.FIELD_CLIP),
                     "route_ahead_m": list(tp.ROUTE_AHEAD), "route_dim": tp.ROUTE_DIM,
                     "neighbours": tp.NEIGHBOURS, "neighbour_range_m": tp.NEIGHBOUR_RANGE,
                     "neighbour_dim": tp.NEIGHBOUR_DIM},
        "architecture": {"layers": [tp.FEATURE_DIM, *tp.HIDDEN, tp.OUTPUT_DIM], "activation": "gelu",
                         "parameters": int(sum(w.size + b.size for w, b in params))},
        "seed": int(seed),
        "dataset": {**{k: (list(v) if isinstance(v, tuple) else v) for k, v in dataset._asdict().items()},
                    "map": canal.name, "model": "roboat.WITHOUT_CORIOLIS", "dt": roboat.DT},
        "planner_dataset": {**{k: (list(v) if isinstance(v, tuple) else v) for k, v in planner._asdict().items()},
                            "scenario": (f"CanalScenario(learned=False, costs={planner.costs!r}, tracker_start="
                                         f"{planner.tracker_start!r}, planners={planner.planners!r})"),
                            "given": planner_trajectories is not None},
        "training": config._asdict(),
        "counts": {"trajectories_requested": int(trajectories), "trajectories_kept": int(trajs.states.shape[0]),
                   "trajectories_dropped": trajs.dropped, "train_trajectories": int(train_trajs.states.shape[0]),
                   "validation_trajectories": int(val_trajs.states.shape[0]), "train_windows": len(x),
                   "validation_windows": len(val_windows.future),
                   "planner_episodes": len(np.unique(ptrajs.group)) if len(ptrajs.states) else 0,
                   "planner_trajectories": len(ptrajs.states), "planner_cut_near_land": int(ptrajs.dropped),
                   "planner_episodes_not_kept": int(ptrajs.skipped),
                   "planner_train_episodes": len(np.unique(ptrain.group)),
                   "planner_validation_episodes": len(np.unique(pval.group)),
                   "planner_train_windows": len(x_p), "planner_validation_windows": len(pval_windows.future),
                   "tracker_train_windows": len(x_t)},
        "time_s": {"dataset": round(tracker_s, 2), "planner_episodes": round(planner_s, 2),
                   "training": round(training_s, 2)},
        "losses": {"initial_train": history[0]["train"], "final_train": history[-1]["train"],
                   "initial_validation": history[0]["validation"], "final_validation": history[-1]["validation"],
                   "history": history},
        "validation": validation,
        "evaluation": evaluation,
        "versions": {"jax": jax.__version__, "optax": optax.__version__, "numpy": np.__version__,
                     "python": platform.python_version()},
        "machine": {"platform": platform.platform(), "backend": jax.default_backend(),
                    "devices": len(jax.devices())},
    }
    path.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
    return meta

"""The vessel-trajectory dataset, the training of ``trajectory.TrajectoryPredictor`` and its evaluation.

One command reproduces the shipped weights: ``biased-mppi train-predictor`` (``train``), which
regenerates the dataset from the seed, trains and evaluates, and writes
``data/vessel_predictor.npz`` (weights + normalisation) and ``data/vessel_predictor.json`` (recipe,
seed, counts, times, losses, validation errors, versions).

Dataset recipe (``DatasetConfig``; single vessels, no interaction, our Roboat ``WITHOUT_CORIOLIS``
in our canal stand-in ``maps.canal``, 10 Hz):
  route:     a start on the centre line of a random branch (west, east, south; between 2 m from its
             open end and 8 m from the junction) and a goal in another branch (probability 0.8) or
             in the same branch at least 15 m further on, either direction (0.2); the route is
             ``CanalMap.global_path`` between them (along the centre lines, via the junction).
  lane:      the route shifted to starboard (to the right of the direction of travel) by a lateral
             offset U(0.5, 2.5) m per trajectory, clamped wherever the channel narrows so that the
             lane keeps CLEARANCE = 1.5 m from the walls (the offset is capped by the half-width of
             the channel minus 1.5 m, taken as a minimum over +-8 m along the route and then smoothed
             over +-3 m; checked with shapely: ``lane_path``). Normals come from the route's
             direction over +-3 m, which rounds the junction's corners.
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
             (vmap over vessels, lax.scan over time).
  filter:    a trajectory is dropped if its hull centre ever comes closer than 0.5 m to land (the
             distance field); the count is reported (``dropped``). Measured: the drops (0.2 %) are
             fast vessels (>= 1.65 m/s) whose goal lies under or just past a bridge: they overshoot
             the 3 m slow-down of ``goal_reference`` and touch a pier.
  split:     trajectories (not windows) shuffled and split 85 / 15 into training / validation.
  windows:   every WINDOW_STRIDE = 5 steps (0.5 s): the HISTORY = 11 states up to the current one,
             and the positions at the next N_OUT = 20 half-seconds (10 s). Windows whose horizon runs
             past the simulated 120 s are dropped (no padding); the simulation goes on after the
             vessel arrives (it holds position at the goal), and windows whose current state is more
             than 2 s after the arrival (first within 1 m of the goal) are dropped, so that resting
             at the goal does not flood the data.

Training (``TrainConfig``): inputs and outputs normalised with the training split's mean and
standard deviation; loss: mean squared error of the normalised body-frame correction to constant
velocity; optax adam with gradient clipping (global norm 1) and a cosine-decayed learning rate
(3e-3 -> 3e-5), mini-batches of 1024 windows drawn uniformly with replacement, fixed seed: the same
seed gives the same dataset and the same weights on the same machine.

Evaluation on the validation windows: ADE (mean over windows and the 20 predicted points of the
position error) and FDE (mean error at 10 s), in metres, for the model and for the constant-velocity
baseline (world velocity held), plus the mean error at 1, 2 and 5 s.

Measured for the shipped weights (``biased-mppi train-predictor`` with its defaults: seed 0, 4000
trajectories, 25000 steps of batch 1024; 2 CPU cores, jax 0.10.2, optax 0.2.9; also in the .json):
  dataset:     3993 trajectories kept, 7 dropped (came within 0.5 m of land); 3394 training /
               599 validation trajectories; 375816 / 69299 windows; generated in 49 s.
  training:    80 s (the whole command ~2 min 20 s); normalised loss 1.00 -> 0.204 (training),
               0.92 -> 0.204 (validation).
  validation:                      ADE     FDE (10 s)   at 1 s   at 2 s   at 5 s     [m]
               learned             0.667   1.80         0.010    0.057    0.475
               constant velocity   1.050   2.63         0.040    0.153    0.825
The remaining error is mostly what cannot be known from 1 s of history: which branch a vessel takes
at the junction, and when it slows down (stop-and-go is random); the model predicts the mean.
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
    "TrainConfig",
    "Trajectories",
    "Windows",
    "default_output",
    "errors",
    "generate_trajectories",
    "lane_path",
    "make_windows",
    "resolve_output",
    "sample_routes",
    "simulate",
    "split_trajectories",
    "train",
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


class TrainConfig(NamedTuple):
    """Optimisation settings (module docstring)."""

    steps: int = 25000
    batch_size: int = 1024
    learning_rate: float = 3e-3
    final_learning_rate: float = 3e-5
    clip_norm: float = 1.0
    chunk: int = 250  # steps per compiled scan (progress reports in between)


class Routes(NamedTuple):
    """Sampled routes of N vessels (NumPy): initial states [N, 6], lanes [N, P, 2] (padded with the
    last point), lane lengths [N] (points), goals [N, 2], cruise speeds [N], look-aheads [N],
    speed factors [N, T] (stop-and-go), offsets [N] (requested), minimum lane clearance [N] (m)."""

    initial: np.ndarray
    lanes: np.ndarray
    lane_points: np.ndarray
    goals: np.ndarray
    speeds: np.ndarray
    lookaheads: np.ndarray
    factors: np.ndarray
    offsets: np.ndarray
    lane_clearance: np.ndarray


class Trajectories(NamedTuple):
    """Simulated vessels that stayed in water: states [N, T + 1, 6] (row 0 initial), goals [N, 2],
    arrival [N] (first step within the arrival radius of the goal, T + 1 if never), dropped: how many
    simulated trajectories were filtered out."""

    states: np.ndarray
    goals: np.ndarray
    arrival: np.ndarray
    dropped: int


class Windows(NamedTuple):
    """history [H, W, 6] (oldest first), future [W, N_OUT, 2] (world positions at t_k)."""

    history: np.ndarray
    future: np.ndarray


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
    return Trajectories(states[keep], routes.goals[keep], arrival[keep].astype(np.int32), int((~keep).sum()))


def make_windows(trajs: Trajectories, config: DatasetConfig | None = None) -> Windows:
    """Cut the trajectories into windows (module docstring)."""
    config = config or DatasetConfig()
    h, span = tp.HISTORY, STEPS_PER_OUT * tp.N_OUT
    total = trajs.states.shape[1]
    current = np.arange(h - 1, total - span, config.window_stride)
    after = round(config.after_arrival_s / roboat.DT)
    rows, cols = [], []
    for n, arrival in enumerate(trajs.arrival):
        c = current[current <= arrival + after]
        rows.append(np.full(len(c), n))
        cols.append(c)
    rows = np.concatenate(rows) if rows else np.zeros(0, int)
    cols = np.concatenate(cols) if cols else np.zeros(0, int)
    history = trajs.states[rows[None, :], cols[None, :] + np.arange(-h + 1, 1)[:, None]]  # [H, W, 6]
    future = trajs.states[rows[:, None], cols[:, None] + STEPS_PER_OUT * np.arange(1, tp.N_OUT + 1)][..., :2]
    return Windows(history.astype(np.float32), future.astype(np.float32))


def split_trajectories(key, trajs: Trajectories, validation: float) -> tuple[Trajectories, Trajectories]:
    """A random (training, validation) split of the trajectories."""
    n = trajs.states.shape[0]
    perm = np.asarray(jax.random.permutation(key, n))
    n_val = max(1, round(validation * n)) if n > 1 else 0
    pick = lambda idx: Trajectories(trajs.states[idx], trajs.goals[idx], trajs.arrival[idx], 0)
    return pick(np.sort(perm[n_val:])), pick(np.sort(perm[:n_val]))


def _to_body(points, state):
    """World points [W, N, 2] -> the body frame of state [W, 6]."""
    c, s = jnp.cos(state[:, 2]), jnp.sin(state[:, 2])
    d = points - state[:, None, :2]
    return jnp.stack([c[:, None] * d[..., 0] + s[:, None] * d[..., 1],
                      -s[:, None] * d[..., 0] + c[:, None] * d[..., 1]], axis=-1)


def _inputs_targets(windows: Windows, field):
    """(features [W, FEATURE_DIM], correction targets [W, OUTPUT_DIM]) of the windows."""
    hist = jnp.asarray(windows.history)
    feats = jax.jit(lambda h: tp.features(h, field))(hist)
    body = _to_body(jnp.asarray(windows.future), hist[-1])
    target = (body - tp.constant_velocity_body(hist)).reshape(body.shape[0], -1)
    return np.asarray(feats), np.asarray(target)


def errors(predicted, future) -> dict:
    """ADE, FDE and the mean error at 1, 2 and 5 s [m] of predicted vs true world positions
    [W, N_OUT, 2]."""
    e = np.linalg.norm(np.asarray(predicted, np.float64) - np.asarray(future, np.float64), axis=-1)
    at = {f"error_{t:g}s": float(e[:, round(t / tp.OUT_DT) - 1].mean()) for t in (1.0, 2.0, 5.0)}
    return {"ade": float(e.mean()), "fde": float(e[:, -1].mean()), **at}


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


def _make_chunk(optimiser, batch_size: int):
    def loss_fn(params, xb, yb):
        return jnp.mean((tp.mlp_apply(params, xb) - yb) ** 2)

    @jax.jit
    def chunk(params, opt_state, x, y, keys):
        def body(carry, key):
            params, opt_state = carry
            idx = jax.random.randint(key, (batch_size,), 0, x.shape[0])
            loss, grads = jax.value_and_grad(loss_fn)(params, x[idx], y[idx])
            updates, opt_state = optimiser.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), loss

        (params, opt_state), losses = jax.lax.scan(body, (params, opt_state), keys)
        return params, opt_state, jnp.mean(losses)

    return chunk, jax.jit(loss_fn)


def train(out: Path | None = None, *, trajectories: int = 4000, steps: int = 25000, seed: int = 0,
          dataset: DatasetConfig | None = None, config: TrainConfig | None = None,
          progress: Callable[[str, int, int, dict], None] | None = None) -> dict:
    """Generate the dataset, train, evaluate on the validation split, write ``out`` (an .npz file, or
    a folder that receives ``vessel_predictor.npz``; default: the shipped weights) and the .json
    metadata beside it. ``progress(stage, done, total, info)`` is called as it goes (stages
    "dataset", "training", "evaluation"). Returns the metadata."""
    config = (config or TrainConfig())._replace(steps=int(steps))
    dataset = dataset or DatasetConfig()
    report = progress or (lambda *args: None)
    key = jax.random.PRNGKey(seed)
    k_data, k_split, k_init, k_train = jax.random.split(key, 4)
    canal = load_canal()
    field = canal.distance_field

    t0 = time.perf_counter()
    report("dataset", 0, 1, {})
    trajs = generate_trajectories(k_data, trajectories, dataset, canal)
    train_trajs, val_trajs = split_trajectories(k_split, trajs, dataset.validation)
    train_windows, val_windows = make_windows(train_trajs, dataset), make_windows(val_trajs, dataset)
    x, y = _inputs_targets(train_windows, field)
    x_val, y_val = _inputs_targets(val_windows, field)
    dataset_s = time.perf_counter() - t0
    report("dataset", 1, 1, {"windows": len(x)})

    x_mean, x_std = x.mean(0), np.maximum(x.std(0), 1e-3)
    y_mean, y_std = y.mean(0), np.maximum(y.std(0), 1e-3)
    xn, yn = jnp.asarray((x - x_mean) / x_std), jnp.asarray((y - y_mean) / y_std)
    xn_val, yn_val = jnp.asarray((x_val - x_mean) / x_std), jnp.asarray((y_val - y_mean) / y_std)

    schedule = optax.cosine_decay_schedule(config.learning_rate, config.steps,
                                           alpha=config.final_learning_rate / config.learning_rate)
    optimiser = optax.chain(optax.clip_by_global_norm(config.clip_norm), optax.adam(schedule))
    params = tp.mlp_init(k_init)
    opt_state = optimiser.init(params)
    chunk, loss_fn = _make_chunk(optimiser, config.batch_size)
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
    hist_val = jnp.asarray(val_windows.history)
    predicted = jax.jit(lambda p, h: p.predict(h, field))(predictor, hist_val)
    validation = {"model": errors(predicted, val_windows.future),
                  "constant_velocity": errors(tp.constant_velocity(hist_val), val_windows.future)}
    report("evaluation", 1, 1, validation)

    path = resolve_output(out)
    tp.save_predictor(predictor, path)
    meta = {
        "model": "vessel trajectory predictor (biased_mppi.predictors.trajectory)",
        "history": tp.HISTORY, "horizon_s": tp.HORIZON_S, "out_dt": tp.OUT_DT, "n_out": tp.N_OUT,
        "features": {"dim": tp.FEATURE_DIM, "fan_ranges_m": list(tp.FAN_RANGES),
                     "fan_bearings_deg": list(tp.FAN_BEARINGS), "field_clip_m": list(tp.FIELD_CLIP)},
        "architecture": {"layers": [tp.FEATURE_DIM, *tp.HIDDEN, tp.OUTPUT_DIM], "activation": "gelu",
                         "parameters": int(sum(w.size + b.size for w, b in params))},
        "seed": int(seed),
        "dataset": {**{k: (list(v) if isinstance(v, tuple) else v) for k, v in dataset._asdict().items()},
                    "map": canal.name, "model": "roboat.WITHOUT_CORIOLIS", "dt": roboat.DT},
        "training": config._asdict(),
        "counts": {"trajectories_requested": int(trajectories), "trajectories_kept": int(trajs.states.shape[0]),
                   "trajectories_dropped": trajs.dropped, "train_trajectories": int(train_trajs.states.shape[0]),
                   "validation_trajectories": int(val_trajs.states.shape[0]), "train_windows": len(x),
                   "validation_windows": len(x_val)},
        "time_s": {"dataset": round(dataset_s, 2), "training": round(training_s, 2)},
        "losses": {"initial_train": history[0]["train"], "final_train": history[-1]["train"],
                   "initial_validation": history[0]["validation"], "final_validation": history[-1]["validation"],
                   "history": history},
        "validation": validation,
        "versions": {"jax": jax.__version__, "optax": optax.__version__, "numpy": np.__version__,
                     "python": platform.python_version()},
        "machine": {"platform": platform.platform(), "backend": jax.default_backend(),
                    "devices": len(jax.devices())},
    }
    path.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
    return meta

"""A learned, interaction-aware trajectory predictor for urban vessels: the learned ancillary's model
(paper Sec. V-B).

A small MLP, trained by ``paper.predictor_training`` on trajectories of our Roboat model in our canal
stand-in map (tracker-driven single vessels and our planners' canal episodes), that predicts a
vessel's next 10 s of positions from its last second, the map, the other vessels' current motion
and, optionally, its route.

Notation (SI units, one row per vessel, A vessels):
  history [H, A, 6]   past Roboat states s = [x, y, psi, u, v, r] (``models.roboat``), oldest first,
                      history[-1] the current state; H = HISTORY = 11 (1 s at 10 Hz).
  p0, psi0, nu0       current world position [A, 2], heading [A], body velocities [u, v, r] [A, 3].
  R(psi0)             body -> world rotation; body frame: +x ahead, +y to port.
  t_k = k OUT_DT      prediction times, k = 1..N_OUT, OUT_DT = 0.5 s, N_OUT = 20 (HORIZON_S = 10 s).
  field               the map's ``DistanceField``: p [..., 2] -> signed distance to land [m].

Features (``features``, [A, FEATURE_DIM = 85], all in the current body frame):
  R(psi0)^T (p_j - p0)          the H - 1 = 10 past positions relative to the current one   (20)
  wrap(psi_j - psi0)            the 10 past headings relative to the current one             (10)
  nu0 = [u, v, r]               the current body velocities                                  (3)
  field(p0 + R(psi0) q)         map context: the signed distance at the vessel itself and at a
                                fan of body-frame points q, FAN_RANGES = (3, 6, 12) m times
                                FAN_BEARINGS = (-90, -45, 0, 45, 90) deg (0 = ahead, + = port),
                                clipped to FIELD_CLIP = [-2, 10] m                           (16)
  known * R(psi0)^T (g_m - p0)  the route (optional, ``route_features``): the vessel's global
                                path (a polyline [P, 2], padded with its last point, e.g.
                                ``CanalLayout.paths``) at arc lengths ROUTE_AHEAD = (2, 4, ..., 20) m
                                beyond the path point nearest p0 (interpolated, clamped at the
                                path's end, like ``maps.local_goal``), zeros when the route is
                                unknown                                                      (20)
  known                         1.0 if the route is known, else 0.0                          (1)
  neighbours (``neighbour_features``): the NEIGHBOURS = 3 nearest other vessels within
                                NEIGHBOUR_RANGE = 20 m, nearest first, each as
                                [R(psi0)^T (p_o - p0), R(psi0)^T (w_o - w0), 1.0] with w the world
                                velocity; absent slots (fewer vessels, out of range or not
                                given) are zeros                                             (15)
One model serves every case: route known or not (per vessel: ``known`` [A]), other vessels given
or not (``others`` [A, M, 6] with ``present`` [A, M]; ``scene_neighbours`` builds them for vessels
that share one scene).

Output: the future positions in the current body frame, as a correction to the constant-velocity
extrapolation (world velocity held: body position t_k [u, v], ``constant_velocity_body``):
  body_k = t_k [u0, v0] + y_std * MLP((features - x_mean) / x_std) + y_mean,
  world_k = p0 + R(psi0) body_k                         -> [A, N_OUT, 2] (``TrajectoryPredictor.predict``).
So an untrained (zero) correction is exactly the constant-velocity baseline (``constant_velocity``).

Architecture: MLP 85 -> 128 -> 128 -> 40 (N_OUT x 2; HIDDEN = (128, 128)), GELU, 32680 weights
(float32, ~130 KB), weights and normalisation statistics in an .npz file (``save_predictor``,
``load_predictor``), training recipe, counts and measured errors in the .json beside it
(``load_metadata``). ``weights_digest`` names the weights that ran.

Formats (the .json's ``format_version``; ``FORMATS``: its number of inputs): 2, route-conditioned,
the first 70 features (everything but the neighbours); 3 (FORMAT_VERSION, what ``train-predictor``
writes), all 85. A predictor reads the first ``inputs`` features, so one feature function serves
both; weights of any other format, or whose first layer does not match their format, are refused.

Shipped weights (package data ``biased_mppi/predictors/data/``, ``SHIPPED``: a name for each, which
``load_predictor``, ``load_metadata`` and ``weights_digest`` accept in place of a path):
  "v3"  vessel_predictor.npz     format 3, the default (``DEFAULT_PREDICTOR``)
  "v2"  vessel_predictor_v2.npz  format 2, the weights the committed canal campaigns of Table II ran
                                 (``scenarios.canal.CanalScenario.predictor``)

At the control rate: ``predict_at_control_rate`` interpolates a prediction linearly, with the current
position at t = 0, onto t = 0, dt, ..., steps dt (held at the last point beyond HORIZON_S).

Rationale and measurements: docs/predictor.md.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi import numerics

__all__ = [
    "DEFAULT_PREDICTOR",
    "DEFAULT_WEIGHTS",
    "FAN_BEARINGS",
    "FAN_RANGES",
    "FEATURE_DIM",
    "FORMATS",
    "FORMAT_VERSION",
    "HIDDEN",
    "HISTORY",
    "HORIZON_S",
    "N_OUT",
    "OUTPUT_DIM",
    "OUT_DT",
    "ROUTE_AHEAD",
    "NEIGHBOURS",
    "NEIGHBOUR_DIM",
    "NEIGHBOUR_RANGE",
    "ROUTE_DIM",
    "SHIPPED",
    "TrajectoryPredictor",
    "constant_velocity",
    "constant_velocity_body",
    "features",
    "load_metadata",
    "load_predictor",
    "mlp_apply",
    "mlp_init",
    "neighbour_features",
    "predict_at_control_rate",
    "route_features",
    "save_predictor",
    "scene_neighbours",
    "shipped_digests",
    "to_world",
]

HISTORY = 11  # states: the current one + 10 past (1 s at 10 Hz)
HORIZON_S = 10.0  # s predicted
OUT_DT = 0.5  # s between predicted points
N_OUT = round(HORIZON_S / OUT_DT)  # 20
STATE_DT = 0.1  # s between history states (roboat.DT)
FAN_RANGES = (3.0, 6.0, 12.0)  # m
FAN_BEARINGS = (-90.0, -45.0, 0.0, 45.0, 90.0)  # deg, 0 ahead, + to port
FIELD_CLIP = (-2.0, 10.0)  # m
ROUTE_AHEAD = tuple(2.0 * np.arange(1, 11))  # m along the route beyond its point nearest the vessel
ROUTE_DIM = 2 * len(ROUTE_AHEAD) + 1  # 21: the route points and the "route known" flag
NEIGHBOURS = 3  # other vessels seen, nearest first
NEIGHBOUR_RANGE = 20.0  # m: farther vessels are not seen
NEIGHBOUR_DIM = 5 * NEIGHBOURS  # 15: relative position, relative velocity and a flag each
FEATURE_DIM = 3 * (HISTORY - 1) + 3 + 1 + len(FAN_RANGES) * len(FAN_BEARINGS) + ROUTE_DIM + NEIGHBOUR_DIM  # 85
FORMAT_VERSION = 3  # 1: no route features (49 inputs); 2: route-conditioned (70); 3: + neighbours (85)
FORMATS = {2: FEATURE_DIM - NEIGHBOUR_DIM, 3: FEATURE_DIM}  # format_version -> inputs (the first features)
SHIPPED = {"v3": "vessel_predictor.npz", "v2": "vessel_predictor_v2.npz"}  # name -> package data file
DEFAULT_PREDICTOR = "v3"
OUTPUT_DIM = 2 * N_OUT  # 40
HIDDEN = (128, 128)
DEFAULT_WEIGHTS = SHIPPED["v3"]


def _fan_points() -> np.ndarray:
    """q [F, 2]: the body-frame points of the map context (the vessel itself first)."""
    pts = [(0.0, 0.0)]
    for rng in FAN_RANGES:
        for b in np.deg2rad(FAN_BEARINGS):
            pts.append((rng * np.cos(b), rng * np.sin(b)))
    return np.asarray(pts, np.float32)


FAN = _fan_points()
TIMES = (OUT_DT * np.arange(1, N_OUT + 1)).astype(np.float32)  # t_k [N_OUT]


def _rotation(psi):
    """(cos, sin) [A] of the current headings."""
    return numerics.cos(psi), numerics.sin(psi)


@jax.jit  # called op by op (tests, data preparation) it would compile every primitive
def route_features(current, routes=None, known=None):
    """The route part [A, ROUTE_DIM] of the features (module docstring) of vessels in state current
    [A, 6] with global paths routes [A, P, 2] (padded with their last point) or None (nobody's route
    known); known [A] bool (default: all True when routes are given). Unknown routes give zeros (also
    for NaN paths)."""
    current = jnp.asarray(current, jnp.float32)
    a = current.shape[0]
    if routes is None:
        return jnp.zeros((a, ROUTE_DIM), jnp.float32)
    routes = jnp.asarray(routes, jnp.float32)
    known = jnp.ones(a, bool) if known is None else jnp.asarray(known, bool)
    ahead = jnp.asarray(ROUTE_AHEAD, jnp.float32)

    def one(path, p0):
        arc = jnp.concatenate([jnp.zeros(1), jnp.cumsum(jnp.linalg.norm(jnp.diff(path, axis=0), axis=1))])
        nearest = jnp.argmin(jnp.sum((path - p0) ** 2, axis=1))
        target = jnp.minimum(arc[nearest] + ahead, arc[-1])
        return jnp.stack([jnp.interp(target, arc, path[:, 0]), jnp.interp(target, arc, path[:, 1])], axis=-1)

    points = jax.vmap(one)(routes, current[:, :2])  # [A, R, 2] world
    c, s = _rotation(current[:, 2])
    d = points - current[:, None, :2]
    bx = c[:, None] * d[..., 0] + s[:, None] * d[..., 1]
    by = -s[:, None] * d[..., 0] + c[:, None] * d[..., 1]
    body = jnp.stack([bx, by], axis=-1).reshape(a, -1)
    body = jnp.where(known[:, None], body, 0.0)
    return jnp.concatenate([body, known[:, None].astype(jnp.float32)], axis=1)


def _world_velocity(state):
    """[..., 2] the world-frame velocity of states [..., 6]."""
    c, s = _rotation(state[..., 2])
    u, v = state[..., 3], state[..., 4]
    return jnp.stack([c * u - s * v, s * u + c * v], axis=-1)


@jax.jit  # called op by op (tests, data preparation) it would compile every primitive
def neighbour_features(current, others=None, present=None):
    """The neighbour part [A, NEIGHBOUR_DIM] of the features (module docstring) of vessels in state
    current [A, 6] seeing others [A, M, 6] (row a: the vessels that vessel a sees; None: nobody), of
    which present [A, M] bool are there (default: all). The NEIGHBOURS nearest present ones within
    NEIGHBOUR_RANGE fill the slots, nearest first; non-finite states count as absent."""
    current = jnp.asarray(current, jnp.float32)
    a = current.shape[0]
    if others is None or others.shape[1] == 0:
        return jnp.zeros((a, NEIGHBOUR_DIM), jnp.float32)
    others = jnp.asarray(others, jnp.float32)
    m = others.shape[1]
    present = jnp.ones((a, m), bool) if present is None else jnp.asarray(present, bool)
    c, s = _rotation(current[:, 2])
    d = others[..., :2] - current[:, None, :2]  # [A, M, 2]
    dv = _world_velocity(others) - _world_velocity(current)[:, None]
    body = lambda w: jnp.stack([c[:, None] * w[..., 0] + s[:, None] * w[..., 1],
                                -s[:, None] * w[..., 0] + c[:, None] * w[..., 1]], axis=-1)
    rows = jnp.concatenate([body(d), body(dv), jnp.ones((a, m, 1), jnp.float32)], axis=-1)  # [A, M, 5]
    dist = jnp.linalg.norm(d, axis=-1)
    seen = present & jnp.all(jnp.isfinite(rows), axis=-1) & (dist <= NEIGHBOUR_RANGE)
    rows = jnp.where(seen[..., None], rows, 0.0)
    if m < NEIGHBOURS:
        rows = jnp.concatenate([rows, jnp.zeros((a, NEIGHBOURS - m, 5), jnp.float32)], axis=1)
        seen = jnp.concatenate([seen, jnp.zeros((a, NEIGHBOURS - m), bool)], axis=1)
        dist = jnp.concatenate([dist, jnp.full((a, NEIGHBOURS - m), jnp.inf)], axis=1)
    order = jnp.argsort(jnp.where(seen, jnp.nan_to_num(dist, nan=jnp.inf), jnp.inf), axis=1)[:, :NEIGHBOURS]
    return jnp.take_along_axis(rows, order[..., None], axis=1).reshape(a, NEIGHBOUR_DIM)


def scene_neighbours(current):
    """(others [A, A - 1, 6], present [A, A - 1]): for vessels in state current [A, 6] that share one
    scene, each vessel's view of all the others (``neighbour_features``, ``features``)."""
    current = jnp.asarray(current)
    a = current.shape[0]
    idx = np.asarray([[j for j in range(a) if j != i] for i in range(a)], np.int32).reshape(a, max(a - 1, 0))
    return current[idx], jnp.ones(idx.shape, bool)


def features(history, field, routes=None, known=None, others=None, present=None):
    """The model inputs [A, FEATURE_DIM] of history [H, A, 6] (module docstring); field: DistanceField;
    routes [A, P, 2] or None, known [A] bool or None (``route_features``); others [A, M, 6] or None,
    present [A, M] bool or None (``neighbour_features``)."""
    history = jnp.asarray(history, jnp.float32)
    cur = history[-1]
    p0, psi0 = cur[:, :2], cur[:, 2]
    c, s = _rotation(psi0)
    d = history[:-1, :, :2] - p0  # [H-1, A, 2]
    bx = c * d[..., 0] + s * d[..., 1]
    by = -s * d[..., 0] + c * d[..., 1]
    past = jnp.stack([bx, by], axis=-1).transpose(1, 0, 2).reshape(cur.shape[0], -1)  # [A, 2(H-1)]
    dpsi = numerics.wrap_angle(history[:-1, :, 2] - psi0).T  # [A, H-1]
    q = jnp.asarray(FAN)
    wx = p0[:, None, 0] + c[:, None] * q[None, :, 0] - s[:, None] * q[None, :, 1]
    wy = p0[:, None, 1] + s[:, None] * q[None, :, 0] + c[:, None] * q[None, :, 1]
    dist = jnp.clip(field(jnp.stack([wx, wy], axis=-1)), *FIELD_CLIP)  # [A, F]
    route = route_features(cur, routes, known)
    near = neighbour_features(cur, others, present)
    return jnp.concatenate([past, dpsi, cur[:, 3:6], dist.astype(jnp.float32), route, near], axis=1)


def constant_velocity_body(history):
    """The constant-velocity extrapolation [A, N_OUT, 2] in the current body frame: t_k [u0, v0]."""
    cur = jnp.asarray(history, jnp.float32)[-1]
    return jnp.asarray(TIMES)[None, :, None] * cur[:, None, 3:5]


def to_world(body, state):
    """Body-frame points body [A, N, 2] of vessels in state [A, 6] -> world frame [A, N, 2]."""
    c, s = _rotation(state[:, 2])
    x = state[:, None, 0] + c[:, None] * body[..., 0] - s[:, None] * body[..., 1]
    y = state[:, None, 1] + s[:, None] * body[..., 0] + c[:, None] * body[..., 1]
    return jnp.stack([x, y], axis=-1)


def constant_velocity(history):
    """The baseline [A, N_OUT, 2]: world positions with the current world velocity held."""
    cur = jnp.asarray(history, jnp.float32)[-1]
    return to_world(constant_velocity_body(history), cur)


def mlp_init(key, sizes=(FEATURE_DIM, *HIDDEN, OUTPUT_DIM)) -> tuple:
    """((w [n_in, n_out], b [n_out]), ...) with LeCun-normal weights and zero biases; the last layer is
    scaled by 0.1 so that training starts near the constant-velocity baseline."""
    keys = jax.random.split(key, len(sizes) - 1)
    layers = []
    for i, (k, n_in, n_out) in enumerate(zip(keys, sizes[:-1], sizes[1:])):
        w = jax.random.normal(k, (n_in, n_out), jnp.float32) / np.sqrt(n_in)
        if i == len(sizes) - 2:
            w = 0.1 * w
        layers.append((w, jnp.zeros(n_out, jnp.float32)))
    return tuple(layers)


def mlp_apply(params, x):
    """x [B, n_in] -> [B, n_out]: GELU hidden layers, linear output."""
    for w, b in params[:-1]:
        x = jax.nn.gelu(x @ w + b)
    w, b = params[-1]
    return x @ w + b


class TrajectoryPredictor(NamedTuple):
    """A trained predictor (a pytree of float32 arrays; pass it through ``jit`` freely).

    params: ((w, b), ...) the MLP; x_mean, x_std [inputs]: input normalisation of the first
    ``inputs`` features (``FORMATS``); y_mean, y_std [OUTPUT_DIM]: normalisation of the body-frame
    correction to constant velocity (flattened [N_OUT, 2], point-major).
    """

    params: tuple
    x_mean: jax.Array
    x_std: jax.Array
    y_mean: jax.Array
    y_std: jax.Array

    def correction(self, feats):
        """The body-frame correction to constant velocity [A, N_OUT, 2] for features [A, FEATURE_DIM]
        (the first ``inputs`` of them are read)."""
        z = mlp_apply(self.params, (feats[:, : self.inputs] - self.x_mean) / self.x_std)
        return (z * self.y_std + self.y_mean).reshape(feats.shape[0], N_OUT, 2)

    @property
    def inputs(self) -> int:
        """How many of the features it reads (``FORMATS``)."""
        return self.x_mean.shape[0]

    def predict_body(self, history, field, routes=None, known=None, others=None, present=None):
        """Predicted positions [A, N_OUT, 2] in the current body frame of each vessel."""
        return constant_velocity_body(history) + self.correction(features(history, field, routes, known,
                                                                          others, present))

    def predict(self, history, field, routes=None, known=None, others=None, present=None):
        """Predicted world positions [A, N_OUT, 2] at t_k = OUT_DT * (1..N_OUT) after the current state.

        history: [HISTORY, A, 6] past Roboat states, oldest first (history[-1] current);
        field: the map's DistanceField (map context);
        routes: [A, P, 2] the vessels' global paths (padded with their last point), or None: no
        route known for anyone; known: [A] bool, whose routes are known (default: all, when routes
        are given; the others' rows of routes are ignored); others [A, M, 6], present [A, M]: the
        other vessels each one sees (``scene_neighbours(history[-1])`` for one shared scene; None:
        none). Pure JAX, float32, jit/vmap safe."""
        history = jnp.asarray(history, jnp.float32)
        return to_world(self.predict_body(history, field, routes, known, others, present), history[-1])


def save_predictor(predictor: TrajectoryPredictor, path: Path) -> None:
    """Write the weights and normalisation to an .npz file (float32)."""
    arrays = {"x_mean": predictor.x_mean, "x_std": predictor.x_std, "y_mean": predictor.y_mean,
              "y_std": predictor.y_std}
    for i, (w, b) in enumerate(predictor.params):
        arrays[f"w{i}"], arrays[f"b{i}"] = w, b
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **{k: np.asarray(v, np.float32) for k, v in arrays.items()})


def weights_digest(path: str | Path | None = None) -> str:
    """The first 12 hex digits of the sha256 of the weights file (a path, a ``SHIPPED`` name, default
    the default shipped one): which weights ran."""
    return hashlib.sha256(_read_bytes(path, ".npz")).hexdigest()[:12]


def shipped_digests() -> dict:
    """{weights_digest: name} of the shipped weights (``SHIPPED``)."""
    return {weights_digest(name): name for name in SHIPPED}


def _read_bytes(path, suffix: str) -> bytes:
    if path is None or (isinstance(path, str) and path in SHIPPED):
        name = SHIPPED[path or DEFAULT_PREDICTOR].replace(".npz", suffix)
        return resources.files("biased_mppi.predictors").joinpath("data", name).read_bytes()
    return Path(path).with_suffix(suffix).read_bytes()


@functools.cache
def load_predictor(path: str | Path | None = None) -> TrajectoryPredictor:
    """Load a predictor from an .npz file, or shipped weights by name (``SHIPPED``; default
    DEFAULT_PREDICTOR). Cached per path. Raises ValueError for weights of another format (module
    docstring): a .json beside them whose ``format_version`` is not in ``FORMATS``, or a first layer
    whose input size is not that format's (without a .json: not one of ``FORMATS``' sizes); retrain
    with ``biased-mppi train-predictor``."""
    try:
        meta = load_metadata(path)
    except FileNotFoundError:
        meta = None
    where = path or SHIPPED[DEFAULT_PREDICTOR]
    version = None if meta is None else meta.get("format_version", 1)
    if version is not None and version not in FORMATS:
        raise ValueError(f"predictor metadata {where}: format_version {version}, this code reads "
                         f"{sorted(FORMATS)} (route-conditioned, and with neighbours); retrain with "
                         "`biased-mppi train-predictor`")
    with np.load(io.BytesIO(_read_bytes(path, ".npz"))) as data:
        layers = sum(1 for k in data.files if k.startswith("w"))
        params = tuple((jnp.asarray(data[f"w{i}"]), jnp.asarray(data[f"b{i}"])) for i in range(layers))
        stats = tuple(jnp.asarray(data[k]) for k in ("x_mean", "x_std", "y_mean", "y_std"))
    inputs = params[0][0].shape[0]
    allowed = (FORMATS[version],) if version is not None else tuple(FORMATS.values())
    if inputs not in allowed or stats[0].shape != (inputs,):
        raise ValueError(f"predictor weights {where}: {inputs} inputs, this code's formats read "
                         f"{' or '.join(map(str, allowed))} (FORMATS; FEATURE_DIM = {FEATURE_DIM}); retrain with "
                         "`biased-mppi train-predictor`")
    return TrajectoryPredictor(params, *stats)


def load_metadata(path: str | Path | None = None) -> dict:
    """The training metadata (the .json beside the .npz; a path or a ``SHIPPED`` name): recipe, seed,
    counts, times, losses, errors."""
    return json.loads(_read_bytes(path, ".json").decode())


def predict_at_control_rate(pred, current, steps: int, dt: float = 0.1):
    """Linear interpolation of a prediction pred [A, N_OUT, 2] (at t_k = k OUT_DT), with the current
    positions current [A, 2] at t = 0, onto t = 0, dt, ..., steps dt -> [A, steps + 1, 2]. Beyond
    HORIZON_S the last predicted point is held."""
    t = np.minimum(dt * np.arange(int(steps) + 1), HORIZON_S) / OUT_DT  # in units of OUT_DT
    lo = np.minimum(np.floor(t + 1e-6).astype(np.int32), N_OUT - 1)
    frac = jnp.asarray((t - lo)[None, :, None], jnp.float32)
    knots = jnp.concatenate([jnp.asarray(current)[:, None, :], jnp.asarray(pred)], axis=1)  # [A, N_OUT + 1, 2]
    return (1.0 - frac) * knots[:, lo] + frac * knots[:, lo + 1]

"""What the vessel scenarios (the crossing and the canal) share: Biased-IA-MPPI's ancillary controllers,
hull geometry for the metrics, the pose view of joint states, the non-finite cut and step timing.

Joint states are [N + 1, A*6] (``models.roboat``, vessel-major); poses are [N + 1, A, 3] (x, y, psi).
Hulls are LENGTH x WIDTH rectangles centred on a vessel's position and aligned with its heading.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable

import jax
import numpy as np

from biased_mppi.ancillary import vessels
from biased_mppi.core import TwoStageController
from biased_mppi.models import roboat

__all__ = ["ancillary_recipe", "sampling_stages", "poses", "finite_prefix", "interpolate_poses", "hulls_overlap",
           "hull_corners", "vessel_hits", "min_pair_distance", "path_length", "time_chunk"]


def ancillary_recipe(stages: str, num_agents: int, learned: bool = False) -> tuple[Callable, ...]:
    """Factories (no arguments) of Biased-IA-MPPI's ancillary controllers (``ancillary.vessels``): the
    paper's four, Go-Slow, Go-Fast, Braking and Go-to-Goal, then with ``learned`` the learned one (the
    predicted trajectory tracked by H-infinity). Per vessel (``agent_*``) for ``stages="two-stage"``,
    joint ones (every vessel on one controller) for one joint stage. Their number is known without
    building them (building designs the trackers)."""
    if stages == "two-stage":
        makers = (vessels.agent_go_slow, vessels.agent_go_fast, vessels.agent_braking, vessels.agent_go_to_goal)
        return makers + ((vessels.agent_track_prediction,) if learned else ())
    joint = (vessels.go_slow, vessels.go_fast, vessels.braking, vessels.go_to_goal)
    joint += (vessels.track_prediction,) if learned else ()
    return tuple(functools.partial(make, num_agents) for make in joint)


def sampling_stages(controller) -> str:
    """The sampling stages a vessel planner runs: "two-stage" (``core.TwoStageController``) or "joint"."""
    return "two-stage" if isinstance(controller, TwoStageController) else "joint"


def poses(states) -> np.ndarray:
    """Joint states [N + 1, A*6] -> poses [N + 1, A, 3] (float64)."""
    s = np.asarray(states, np.float64)
    return s.reshape(len(s), -1, roboat.STATE_DIM)[:, :, :3]


def finite_prefix(pose: np.ndarray) -> tuple[bool, int]:
    """(all finite, L): the poses [N + 1, A, 3] up to (not including) the first instant with a
    non-finite value, at least one instant; L = N + 1 when everything is finite."""
    ok = np.isfinite(pose).all(axis=(1, 2))
    if ok.all():
        return True, len(pose)
    return False, max(int(np.argmax(~ok)), 1)


def interpolate_poses(pose: np.ndarray, substeps: int) -> np.ndarray:
    """[N + 1, A, 3] poses -> [N * substeps + 1, A, 3], linear in x, y and psi."""
    n = pose.shape[0] - 1
    frac = (np.arange(substeps) / substeps)[None, :, None, None]
    mid = pose[:-1, None] + frac * (pose[1:, None] - pose[:-1, None])
    return np.concatenate([mid.reshape(n * substeps, *pose.shape[1:]), pose[-1:]])


def hulls_overlap(pose_a: np.ndarray, pose_b: np.ndarray, length: float = roboat.LENGTH,
                  width: float = roboat.WIDTH) -> np.ndarray:
    """Whether two rectangular hulls overlap (separating-axis test). pose_*: [..., 3] (x, y, psi)."""
    pose_a, pose_b = np.asarray(pose_a, np.float64), np.asarray(pose_b, np.float64)
    d = pose_b[..., :2] - pose_a[..., :2]
    axes = []
    for pose in (pose_a, pose_b):
        c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
        axes.append((np.stack([c, s], -1), np.stack([-s, c], -1)))
    (fa, la), (fb, lb) = axes
    separated = np.zeros(d.shape[:-1], bool)
    for n in (fa, la, fb, lb):
        def radius(f, l):
            return 0.5 * length * np.abs(np.sum(f * n, -1)) + 0.5 * width * np.abs(np.sum(l * n, -1))
        separated |= np.abs(np.sum(d * n, -1)) > radius(fa, la) + radius(fb, lb)
    return ~separated


def hull_corners(pose: np.ndarray, length: float = roboat.LENGTH, width: float = roboat.WIDTH) -> np.ndarray:
    """[..., 3] poses -> [..., 5, 2] closed rectangles (hull outlines)."""
    pose = np.asarray(pose, np.float64)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [1, 1]], np.float64) * [length / 2, width / 2]
    x = pose[..., None, 0] + c[..., None] * local[:, 0] - s[..., None] * local[:, 1]
    y = pose[..., None, 1] + s[..., None] * local[:, 0] + c[..., None] * local[:, 1]
    return np.stack([x, y], -1)


def vessel_hits(pose: np.ndarray) -> np.ndarray:
    """[L] bool: some two hulls overlap at each instant (poses [L, A, 3])."""
    a = pose.shape[1]
    out = np.zeros(pose.shape[0], bool)
    for i in range(a):
        for j in range(i + 1, a):
            out |= hulls_overlap(pose[:, i], pose[:, j])
    return out


def min_pair_distance(pose: np.ndarray) -> float:
    """The smallest centre distance between any two vessels over poses [L, A, 3]."""
    p = pose[..., :2]
    d = np.linalg.norm(p[:, :, None] - p[:, None, :], axis=-1)
    a = pose.shape[1]
    d[:, np.arange(a), np.arange(a)] = np.inf
    return float(d.min())


def path_length(positions: np.ndarray) -> float:
    """Length of a polyline [L, 2]."""
    return float(np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=1)))


def time_chunk(fn: Callable, args: tuple, steps: int) -> tuple[float, float]:
    """(wall seconds per closed-loop step, seconds to compile) of a jitted ``fn(*args)`` that runs
    ``steps`` steps: the first call compiles (its time minus one timed call), then the mean of two
    timed calls (for the CLI's duration estimates)."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(2):
        jax.block_until_ready(fn(*args))
    run = (time.perf_counter() - t0) / 2
    return run / steps, max(first - run, 0.0)

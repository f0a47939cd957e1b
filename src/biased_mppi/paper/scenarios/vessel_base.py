"""What the vessel scenarios (the crossing and the canal) share: their options, sampling and cost objects
and IA-MPPI planners (``VesselScenario``), Biased-IA-MPPI's ancillary controllers, hull geometry for the
metrics, the pose view of joint states, the non-finite cut and step timing.

Joint states are [N + 1, A*6] (``models.roboat``, vessel-major); poses are [N + 1, A, 3] (x, y, psi).
Hulls are LENGTH x WIDTH rectangles centred on a vessel's position and aligned with its heading.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from typing import ClassVar

import jax
import numpy as np

from biased_mppi.ancillary import hinf, vessels
from biased_mppi.core import Controller, TwoStageController
from biased_mppi.core.presets import sampling_preset
from biased_mppi.models import roboat
from biased_mppi.paper.scenarios import ia_mppi
from biased_mppi.paper.scenarios.base import check_method, check_samples, planner_settings

__all__ = ["VesselScenario", "CHUNK", "LOOKAHEAD", "ancillary_recipe", "sampling_stages", "poses", "finite_prefix",
           "interpolate_poses", "hulls_overlap", "hull_corners", "vessel_hits", "min_pair_distance", "path_length",
           "time_chunk"]

CHUNK = 50  # steps simulated per chunk (an episode stops after the chunk in which it ends)
LOOKAHEAD = 20.0  # m, how far along its global path a vessel's local goal lies
LATER_TERMS = ("overspeed", "contact")  # cost terms added after the committed tables ran (0 in their settings)
LATER_RANGES = {"slow_radius": 3.0}
PLANNER_FORMS = ("vmap", "unrolled")  # how ``ia_mppi.plan_all`` runs the planners of one period  # geometry added after the committed tables ran, with the value they ran at


@dataclasses.dataclass(frozen=True)
class VesselScenario:
    """What a vessel scenario (``crossing.CrossingScenario``, ``canal.CanalScenario``) shares: the options
    (campaign options by field name) of its planners and episodes, the sampling and cost objects built
    once from them, and the IA-MPPI planner of every method.

    A subclass sets ``num_agents``, the fields ``num_steps``, ``name`` and ``methods``, the property
    ``model`` and ``_ancillary_recipe``; with static obstacles, ``_obstacle`` (``ia_mppi.make_controller``'s
    ``obstacle``)."""

    num_agents: ClassVar[int]
    num_steps: int
    horizon: int = 100
    eta_min: float = 5.0
    eta_max: float = 10.0
    temperature: float = 10.0
    chunk: int = CHUNK
    lookahead: float = LOOKAHEAD
    sampling: str = "knots10"  # a preset of ``core.presets``, the same for every method
    # A cost variant of ``ia_mppi.COST_VARIANTS`` (weights and ranges), every method: "hulls", the one Tables I and
    # II were rerun with (docs/vessels.md); the folders made before it name theirs ("ours" or "authors")
    costs: str = "hulls"
    stages: str = "two-stage"  # "two-stage" (IA-MPPI's) or "joint" (one joint sampling stage), every method
    # How the ancillary trackers start a plan (hinf.STARTS): "motion" (bumpless, as the library's do) or "rest"
    # (from zero, what the folders made before the rerun ran: their headers say so)
    tracker_start: str = "motion"
    # How the vessels' planners of one control period run in the compiled episode (PLANNER_FORMS): "unrolled"
    # (traced one by one, cheaper in CPU time) or "vmap" (batched over the egos, what the folders made before the
    # rerun ran): the same plans up to float rounding (docs/vessels.md)
    planners: str = "unrolled"
    _setup: tuple = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self):
        # built once (an unknown preset, cost variant or stages fail here, before anything compiles); the
        # controllers, the closed loop and describe() use these very objects
        if self.stages not in ia_mppi.SAMPLING:
            raise ValueError(f"stages must be one of {list(ia_mppi.SAMPLING)}, got {self.stages!r}")
        hinf.check_start(self.tracker_start)
        if self.planners not in PLANNER_FORMS:
            raise ValueError(f"planners must be one of {list(PLANNER_FORMS)}, got {self.planners!r}")
        object.__setattr__(self, "_setup", (sampling_preset(self.sampling), ia_mppi.cost_variant(self.costs)))

    def sampler_and_filter(self):
        """The (sampler, plan_filter or None) every method's controllers get (``sampling_preset``)."""
        return self._setup[0]

    def cost_settings(self) -> tuple[ia_mppi.CostWeights, ia_mppi.RuleGeometry]:
        """The (weights, geometry) every method plans with (``ia_mppi.cost_variant(costs)``)."""
        return self._setup[1]

    # ------------------------------------------------------------------ recipes
    def uses_samples(self, method: str) -> bool:
        return method in self.methods

    def check(self, method: str, num_samples: int | None) -> None:
        """ValueError (one line) unless (method, K) can run; builds nothing."""
        check_method(self.name, method, self.methods)
        check_samples(self.name, method, num_samples, len(self._ancillary_recipe(method)))

    def _ancillary_recipe(self, method: str) -> tuple[Callable, ...]:
        """Factories of the method's ancillary controllers (``ancillary_recipe``; () for none)."""
        raise NotImplementedError

    def _obstacle(self) -> Callable | None:
        """The planners' static-obstacle term (p [2] -> cost), None without static obstacles."""
        return None

    @functools.cache
    def ancillary(self, method: str) -> tuple:
        """The method's ancillary controllers (``_ancillary_recipe``), built once."""
        return tuple(make() for make in self._ancillary_recipe(method))

    def controller(self, method: str, num_samples: int, **overrides) -> Controller | TwoStageController:
        """A fresh planner of ``method`` (``overrides``: more ``MPPIConfig`` settings)."""
        check_method(self.name, method, self.methods)
        sampler, plan_filter = self.sampler_and_filter()
        overrides = {"sampler": sampler, "plan_filter": plan_filter, **overrides}
        weights, geometry = self.cost_settings()
        return ia_mppi.make_controller(self.num_agents, num_samples, self.ancillary(method), horizon=self.horizon,
                                       eta=(self.eta_min, self.eta_max), temperature=self.temperature,
                                       weights=weights, geometry=geometry, obstacle=self._obstacle(),
                                       model=self.model, sampling=self.stages, **overrides)

    @functools.lru_cache(maxsize=16)  # shared by every vessel scenario (8 per scenario)
    def _controller(self, method: str, num_samples: int) -> Controller | TwoStageController:
        """The planner that runs (and that ``describe`` reads), built once per (method, K)."""
        self.check(method, num_samples)
        return self.controller(method, num_samples)

    # ------------------------------------------------------------------ describe()
    def describe_planner(self, ctrl) -> dict:
        """The planner part of ``describe()``, read from the planner ``ctrl``: ``base.planner_settings``
        (Sigma_s per vessel) with the sampling stages and the noise (preset, sampler, plan filter), then,
        for a planner with ancillary controllers whose trackers start from the motion, ``tracker_start``
        (absent for "rest", what every run before the option did), and ``planners`` where it is not "vmap"."""
        cfg = ctrl.config
        noise = {"preset": self.sampling, "sampler": repr(cfg.sampler), "plan_filter": repr(cfg.plan_filter)}
        settings = planner_settings(ctrl, roboat.INPUT_DIM, sampling=sampling_stages(ctrl), noise=noise)
        # recorded when it is not "rest", the start of every run made before the option existed
        recorded = settings["ancillary"] and self.tracker_start != "rest"
        return {**settings, **({"tracker_start": self.tracker_start} if recorded else {}),
                **({"planners": self.planners} if self.planners != "vmap" else {})}

    def plans_unrolled(self) -> bool:
        """Whether ``ia_mppi.plan_all`` traces the planners one by one (``planners="unrolled"``)."""
        return self.planners == "unrolled"

    def describe_costs(self) -> dict:
        """The cost part of ``describe()``: the variant's name, its weights and its geometry. A term added
        after runs were committed (``LATER_TERMS``) is recorded only where its weight is not 0, so the
        settings of every earlier run read the same; so is a range added later (``LATER_RANGES``) only where it
        differs from the value those runs had."""
        weights, geometry = self.cost_settings()
        recorded = {k: v for k, v in weights._asdict().items() if k not in LATER_TERMS or v != 0.0}
        ranges = {k: v for k, v in geometry._asdict().items() if k not in LATER_RANGES or v != LATER_RANGES[k]}
        return {"costs": self.costs, "weights": recorded, "geometry": ranges}


def ancillary_recipe(stages: str, num_agents: int, learned: bool = False,
                     start: str = hinf.STARTS[0], slow_radius: float = vessels.SLOW_RADIUS) -> tuple[Callable, ...]:
    """Factories (no arguments) of Biased-IA-MPPI's ancillary controllers (``ancillary.vessels``): the
    paper's four, Go-Slow, Go-Fast, Braking and Go-to-Goal, then with ``learned`` the learned one (the
    predicted trajectory tracked by H-infinity); the trackers start every plan as ``start`` says
    (``hinf.STARTS``) and Go-to-Goal slows down inside ``slow_radius`` (the cost's ``RuleGeometry``). Per vessel (``agent_*``) for ``stages="two-stage"``, joint ones (every vessel on
    one controller) for one joint stage. Their number is known without building them (building designs
    the trackers)."""

    def tracked(make):
        return functools.partial(make, start=start)

    if stages == "two-stage":
        makers = (vessels.agent_go_slow, vessels.agent_go_fast, tracked(vessels.agent_braking),
                  functools.partial(vessels.agent_go_to_goal, start=start, slow_radius=slow_radius))
        return makers + ((tracked(vessels.agent_track_prediction),) if learned else ())
    joint = (vessels.go_slow, vessels.go_fast, tracked(vessels.braking),
             functools.partial(vessels.go_to_goal, start=start, slow_radius=slow_radius))
    joint += (tracked(vessels.track_prediction),) if learned else ()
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

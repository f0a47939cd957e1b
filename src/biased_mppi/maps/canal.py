"""A canal map: water polygons with bridge piers, and a precomputed signed distance field.

The shipped map (``data/herengracht_standin.json``) is **a stand-in of our own design** for the
paper's Herengracht section, whose occupancy raster is not public: a 3-way junction of about
139 x 71 m whose west arm and south branch each pass under a bridge that narrows the channel from
12 m to 6 m. Shapely is the ground truth (``CanalMap.water``); planners use ``DistanceField``, a
signed distance to the nearest land (positive on water, negative on land) sampled once on a regular
grid with shapely and looked up bilinearly in JAX (cheap inside batched rollouts).
"""

from __future__ import annotations

import dataclasses
import functools
import json
from importlib import resources

import jax.numpy as jnp
import numpy as np
import shapely
from shapely.geometry import Polygon

__all__ = ["CanalMap", "ClearanceMask", "DistanceField", "load_canal", "local_goal", "resample"]


@dataclasses.dataclass(frozen=True, eq=False)
class DistanceField:
    """Signed distance to land on a grid: values [ny, nx] at x0 + i res, y0 + j res (metres)."""

    values: np.ndarray
    origin: tuple[float, float]
    resolution: float

    def __call__(self, p):
        """Bilinear lookup at p [..., 2] (JAX); outside the grid the border value is used."""
        v = jnp.asarray(self.values, jnp.float32)
        ny, nx = self.values.shape
        gx = (p[..., 0] - self.origin[0]) / self.resolution
        gy = (p[..., 1] - self.origin[1]) / self.resolution
        gx = jnp.clip(gx, 0.0, nx - 1.000001)
        gy = jnp.clip(gy, 0.0, ny - 1.000001)
        ix, iy = jnp.floor(gx).astype(jnp.int32), jnp.floor(gy).astype(jnp.int32)
        fx, fy = gx - ix, gy - iy
        v00, v10 = v[iy, ix], v[iy, ix + 1]
        v01, v11 = v[iy + 1, ix], v[iy + 1, ix + 1]
        return (1 - fy) * ((1 - fx) * v00 + fx * v10) + fy * ((1 - fx) * v01 + fx * v11)

    def mask(self, clearance: float, resolution: float = 0.1) -> ClearanceMask:
        """The ``ClearanceMask`` of ``self(p) < clearance`` on a grid of ``resolution`` m."""
        ny, nx = self.values.shape
        x0, y0 = self.origin
        x1, y1 = x0 + (nx - 1) * self.resolution, y0 + (ny - 1) * self.resolution
        xs = np.arange(x0, x1 + resolution / 2, resolution)
        ys = np.arange(y0, y1 + resolution / 2, resolution)
        gx, gy = np.meshgrid((xs - x0) / self.resolution, (ys - y0) / self.resolution)
        near = _bilinear(self.values, gx, gy) < clearance
        return ClearanceMask(near=near, origin=(x0, y0), resolution=resolution, clearance=float(clearance))


@dataclasses.dataclass(frozen=True, eq=False)
class ClearanceMask:
    """Where a point is within ``clearance`` m of land, on a fine grid: ``near`` [ny, nx] bool at
    x0 + i res, y0 + j res; ``__call__`` looks up the nearest cell (one gather, no interpolation).

    Made by ``DistanceField.mask``: the field's bilinear value thresholded at every cell, so the mask
    says what ``field(p) < clearance`` says, up to half a cell in position. Measured: the bilinear
    field's four gathers were a third of a four-vessel canal planner step (K = 1000)."""

    near: np.ndarray
    origin: tuple[float, float]
    resolution: float
    clearance: float

    def __call__(self, p):
        """p [..., 2] -> bool [...] (JAX); outside the grid the border cell is used."""
        ny, nx = self.near.shape
        table = jnp.asarray(self.near.reshape(-1), jnp.bool_)
        ix = jnp.clip(jnp.round((p[..., 0] - self.origin[0]) / self.resolution), 0, nx - 1).astype(jnp.int32)
        iy = jnp.clip(jnp.round((p[..., 1] - self.origin[1]) / self.resolution), 0, ny - 1).astype(jnp.int32)
        return table[iy * nx + ix]


def _bilinear(values: np.ndarray, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """``DistanceField.__call__`` in NumPy at grid coordinates gx, gy (float64)."""
    ny, nx = values.shape
    gx = np.clip(gx, 0.0, nx - 1.000001)
    gy = np.clip(gy, 0.0, ny - 1.000001)
    ix, iy = np.floor(gx).astype(int), np.floor(gy).astype(int)
    fx, fy = gx - ix, gy - iy
    v = values.astype(np.float64)
    return ((1 - fy) * ((1 - fx) * v[iy, ix] + fx * v[iy, ix + 1])
            + fy * ((1 - fx) * v[iy + 1, ix] + fx * v[iy + 1, ix + 1]))


@dataclasses.dataclass(frozen=True, eq=False)
class CanalMap:
    """Water as one shapely polygon (bridge piers cut out), its bounds and the ends of its branches."""

    name: str
    water: Polygon
    bounds: tuple[float, float, float, float]
    branch_ends: dict
    junction: tuple[float, float] = (0.0, 0.0)
    note: str = ""

    def in_water(self, points) -> np.ndarray:
        """points [N, 2] -> bool [N] (shapely, exact)."""
        return shapely.contains_xy(self.water, np.asarray(points)[:, 0], np.asarray(points)[:, 1])

    @functools.cached_property
    def land(self):
        """Everything inside the bounds that is not water (quays and bridge piers)."""
        return shapely.box(*self.bounds).difference(self.water)

    def signed_distance(self, points) -> np.ndarray:
        """Exact signed distance to land (positive in water) for points [N, 2] (shapely). The open
        ends of the branches at the map's edge are not walls."""
        points = np.asarray(points, np.float64)
        pts = shapely.points(points)
        wet = shapely.intersects_xy(self.water, points[:, 0], points[:, 1])  # the water's edge counts as water
        return np.where(wet, shapely.distance(pts, self.land), -shapely.distance(pts, self.water))

    def global_path(self, start, goal, spacing: float = 0.5) -> np.ndarray:
        """A path [P, 2] through the water from ``start`` to ``goal`` (points in two branches, or in
        the same one): along the branch centre lines via the junction, resampled every ``spacing`` m.
        Each point is first projected onto its branch's centre line (start -> its centre-line foot ->
        junction -> the goal's foot -> goal)."""
        start, goal = np.asarray(start, float), np.asarray(goal, float)
        jx = np.asarray(self.junction, float)
        feet = []
        for p in (start, goal):
            end = np.asarray(min(self.branch_ends.values(), key=lambda e: _segment_distance(p, np.asarray(e), jx)))
            feet.append(_project(p, end, jx))
        same_branch = np.allclose(_unit(feet[0] - jx), _unit(feet[1] - jx))
        corners = [start, feet[0], feet[1], goal] if same_branch else [start, feet[0], jx, feet[1], goal]
        return resample(np.array(corners), spacing)

    @functools.cached_property
    def distance_field(self) -> DistanceField:
        return self.make_distance_field(0.25)

    @functools.cache
    def clearance_mask(self, clearance: float, resolution: float = 0.1) -> ClearanceMask:
        """Where the distance field is below ``clearance`` m (``DistanceField.mask``), cached."""
        return self.distance_field.mask(clearance, resolution)

    def make_distance_field(self, resolution: float) -> DistanceField:
        x0, y0, x1, y1 = self.bounds
        xs = np.arange(x0, x1 + resolution / 2, resolution)
        ys = np.arange(y0, y1 + resolution / 2, resolution)
        gx, gy = np.meshgrid(xs, ys)
        values = self.signed_distance(np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
        return DistanceField(values=values.astype(np.float32), origin=(x0, y0), resolution=resolution)


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else v


def _project(p, a, b):
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return a + t * ab


def _segment_distance(p, a, b) -> float:
    return float(np.linalg.norm(p - _project(p, a, b)))


def resample(polyline, spacing: float) -> np.ndarray:
    """Points every ``spacing`` metres along a polyline [M, 2] (first and last kept)."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > 1e-9])
    polyline, s = polyline[keep], s[keep]
    if s[-1] == 0.0:
        return polyline[:1]
    q = np.append(np.arange(0.0, s[-1], spacing), s[-1])
    return np.column_stack([np.interp(q, s, polyline[:, 0]), np.interp(q, s, polyline[:, 1])])


def local_goal(path, position, lookahead: float):
    """The point of ``path`` [P, 2] ``lookahead`` metres beyond the path point nearest ``position`` (JAX)."""
    path = jnp.asarray(path)
    seg = jnp.linalg.norm(jnp.diff(path, axis=0), axis=1)
    s = jnp.concatenate([jnp.zeros(1), jnp.cumsum(seg)])
    nearest = jnp.argmin(jnp.sum((path - position) ** 2, axis=1))
    target = jnp.minimum(s[nearest] + lookahead, s[-1])
    return jnp.stack([jnp.interp(target, s, path[:, 0]), jnp.interp(target, s, path[:, 1])])


def _polygon(coords) -> Polygon:
    return Polygon([tuple(c) for c in coords])


@functools.cache
def load_canal(name: str = "herengracht_standin") -> CanalMap:
    """Load a shipped map (``biased_mppi/maps/data/NAME.json``)."""
    text = resources.files("biased_mppi.maps").joinpath("data", f"{name}.json").read_text()
    data = json.loads(text)
    water = _polygon(data["water"])
    for pier in data.get("bridges", []):
        water = water.difference(_polygon(pier))
    return CanalMap(name=data["name"], water=water, bounds=tuple(data["bounds"]),
                    branch_ends={k: tuple(v) for k, v in data["branch_ends"].items()},
                    junction=tuple(data["junction"]), note=data.get("note", ""))

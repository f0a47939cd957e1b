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

__all__ = ["CanalMap", "DistanceField", "load_canal"]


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


@dataclasses.dataclass(frozen=True, eq=False)
class CanalMap:
    """Water as one shapely polygon (bridge piers cut out), its bounds and the ends of its branches."""

    name: str
    water: Polygon
    bounds: tuple[float, float, float, float]
    branch_ends: dict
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

    @functools.cached_property
    def distance_field(self) -> DistanceField:
        return self.make_distance_field(0.25)

    def make_distance_field(self, resolution: float) -> DistanceField:
        x0, y0, x1, y1 = self.bounds
        xs = np.arange(x0, x1 + resolution / 2, resolution)
        ys = np.arange(y0, y1 + resolution / 2, resolution)
        gx, gy = np.meshgrid(xs, ys)
        values = self.signed_distance(np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
        return DistanceField(values=values.astype(np.float32), origin=(x0, y0), resolution=resolution)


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
                    branch_ends={k: tuple(v) for k, v in data["branch_ends"].items()}, note=data.get("note", ""))

"""Maps of static obstacles: polygons (shapely, the ground truth) and distance fields (JAX lookups)."""

from biased_mppi.maps.canal import CanalMap, ClearanceMask, DistanceField, load_canal, local_goal, resample

__all__ = ["CanalMap", "ClearanceMask", "DistanceField", "load_canal", "local_goal", "resample"]

"""The canal stand-in map: valid polygons, connected branches, distance field against shapely."""

import json
from importlib import resources

import jax
import numpy as np
from shapely.geometry import LineString, Polygon

from biased_mppi.maps import load_canal


def test_map_polygons_are_closed_valid_and_the_channel_is_connected():
    data = json.loads(resources.files("biased_mppi.maps").joinpath("data", "herengracht_standin.json").read_text())
    for ring in [data["water"], *data["bridges"]]:
        assert ring[0] == ring[-1], "polygons are closed"
        assert Polygon(ring).is_valid, "no self-intersection"
    canal = load_canal()
    assert canal.water.is_valid and canal.water.geom_type == "Polygon"  # one connected body of water
    x0, y0, x1, y1 = canal.bounds
    assert (x1 - x0, y1 - y0) == (139.0, 71.0)
    ends = canal.branch_ends
    assert canal.in_water(np.array(list(ends.values()))).all()
    # Every branch reaches every other along the channel centre lines, through the junction.
    junction = (68.0, 50.0)
    for a in ends.values():
        assert canal.water.contains(LineString([a, junction])), a
    # The bridges narrow the channel: 6 m between the piers, 12 m elsewhere.
    width = lambda line: LineString(line).intersection(canal.water).length  # noqa: E731
    np.testing.assert_allclose(width([(31, 40), (31, 60)]), 6.0)
    np.testing.assert_allclose(width([(50, 40), (50, 60)]), 12.0)
    np.testing.assert_allclose(width([(55, 16), (80, 16)]), 6.0)
    # The open ends of the branches are not walls: at the west end the nearest land is the quay, 6 m away.
    np.testing.assert_allclose(canal.signed_distance(np.array([[0.0, 50.0], [100.0, 40.0]])), [6.0, -4.0], atol=1e-9)


def test_distance_field_agrees_with_shapely():
    # Tolerance: bilinear interpolation on a 0.25 m grid is exact along straight walls and errs at most
    # ~0.1 m next to corners (measured: 0.089 m max on 20,000 random points); tested at 0.15 m.
    canal = load_canal()
    field = canal.distance_field
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = canal.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 4000), rng.uniform(y0, y1, 4000)])
    exact = canal.signed_distance(pts)
    approx = np.asarray(jax.jit(field)(pts))
    err = np.abs(approx - exact)
    assert err.max() < 0.15, err.max()
    assert np.all(np.sign(approx[np.abs(exact) > 0.2]) == np.sign(exact[np.abs(exact) > 0.2]))
    # Batched under vmap with a leading sample axis, as a rollout would call it.
    batched = jax.vmap(field)(pts.reshape(40, 100, 2))
    np.testing.assert_allclose(np.asarray(batched).ravel(), approx, atol=1e-5)


def test_clearance_mask_says_what_the_thresholded_field_says():
    canal = load_canal()
    field, mask = canal.distance_field, canal.clearance_mask(0.7)
    assert canal.clearance_mask(0.7) is mask  # cached
    rng = np.random.default_rng(1)
    x0, y0, x1, y1 = canal.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 20000), rng.uniform(y0, y1, 20000)]).astype(np.float32)
    near = np.asarray(jax.jit(mask)(pts))
    value = np.asarray(field(pts))
    # Nearest cell of a 0.1 m grid: they may disagree only within half a cell's diagonal of the threshold.
    disagree = near != (value < 0.7)
    assert np.all(np.abs(value[disagree] - 0.7) < 0.08), np.abs(value[disagree] - 0.7).max()
    assert disagree.mean() < 0.01 and 0.05 < near.mean() < 0.95
    np.testing.assert_array_equal(np.asarray(jax.vmap(mask)(pts.reshape(200, 100, 2))).ravel(), near)


def test_global_paths_stay_in_water_and_local_goals_follow_them():
    from biased_mppi.maps import local_goal

    canal = load_canal()
    rng = np.random.default_rng(0)
    # Random starts and goals near each branch's centre line, for every ordered pair of branches.
    ends = canal.branch_ends
    junction = np.array(canal.junction)
    for a in ends:
        for b in ends:
            for _ in range(3):
                t1, t2 = rng.uniform(0.05, 0.7, 2)
                start = np.array(ends[a]) + t1 * (junction - np.array(ends[a])) + rng.uniform(-2, 2, 2)
                goal = np.array(ends[b]) + t2 * (junction - np.array(ends[b])) + rng.uniform(-2, 2, 2)
                path = canal.global_path(start, goal)
                np.testing.assert_allclose(path[0], start)
                np.testing.assert_allclose(path[-1], goal)
                assert canal.in_water(path).all(), (a, b)
                # at least 2 m from any quay except where start or goal themselves are closer
                inner = path[len(path) // 4: -len(path) // 4 or None]
                if len(inner):
                    assert canal.signed_distance(inner).min() > 2.0
                assert np.all(np.linalg.norm(np.diff(path, axis=0), axis=1) <= 0.5 + 1e-9)
    path = canal.global_path(ends["west"], ends["south"])
    g = np.asarray(local_goal(path, np.array([20.0, 50.5]), 5.0))
    np.testing.assert_allclose(g, [25.0, 50.0], atol=0.6)
    g_end = np.asarray(local_goal(path, np.array(ends["south"]) + [0.0, 0.5], 10.0))
    np.testing.assert_allclose(g_end, ends["south"], atol=1e-5)

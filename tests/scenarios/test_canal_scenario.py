"""The canal experiment: seeded layouts, the metrics on hand-made runs, the learned ancillary's
reference, and a short seeded 4-vessel episode."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
import shapely

from biased_mppi.ancillary import vessels
from biased_mppi.models import roboat
from biased_mppi.paper.scenarios import canal
from biased_mppi.paper.scenarios.canal import CanalScenario, give_way_violations, wall_hits
from biased_mppi.paper.scenarios.vessel_base import hull_corners

SCENARIO = CanalScenario()


def _states(tracks):
    """[N + 1, A*6] from per-vessel arrays [N + 1, 3] of (x, y, psi), at zero velocity."""
    n = len(tracks[0])
    out = np.zeros((n, len(tracks), 6))
    for a, t in enumerate(tracks):
        out[:, a, :3] = t
    return out.reshape(n, -1)


def _line(p0, p1, n, psi):
    p = np.linspace(p0, p1, n)
    return np.column_stack([p, np.full(n, psi)])


def _record(states, goals):
    """A hand-made run of joint states [N + 1, A*6] towards goals [A, 2] (no fallbacks, no shares)."""
    n, a = len(states) - 1, len(goals)
    layout = canal.CanalLayout(start=states[0], goals=goals, paths=None, branches=[("west", "east")] * a)
    return canal.CanalRecord(states=states, controls=np.zeros((n, 4 * a)), local_goals=None, planned_states=None,
                             predicted=None, priority=None, shares=None, own_shares=None, eta=None,
                             fallback=np.zeros((n, a), bool), layout=layout, source_names=(), own_source_names=())


# ---------------------------------------------------------------------- layouts
@pytest.mark.parametrize("seed", range(8))
def test_layouts_are_valid_and_seeded(seed):
    lay = SCENARIO.layout(seed)
    again = SCENARIO.layout(seed)
    np.testing.assert_array_equal(lay.start, again.start)
    np.testing.assert_array_equal(lay.goals, again.goals)
    s = lay.start.reshape(canal.NUM_AGENTS, 6)
    starts = s[:, :2]
    assert {b for b, _ in lay.branches} == set(canal.BRANCHES)  # every branch gets a vessel
    assert all(sb != gb for sb, gb in lay.branches)
    for pts in (starts, lay.goals):
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(len(pts)) * 1e9
        assert d.min() >= canal.MIN_SEPARATION - 1e-6
    assert np.all(s[:, 3:] == 0.0)  # at rest
    water = SCENARIO.canal
    assert water.in_water(starts).all() and water.in_water(lay.goals).all()
    assert (water.signed_distance(starts) > 2.0).all()
    for a in range(canal.NUM_AGENTS):  # global paths: from the start to the goal, in water throughout
        path = lay.paths[a]
        np.testing.assert_allclose(path[0], starts[a], atol=1e-4)
        np.testing.assert_allclose(path[-1], lay.goals[a], atol=1e-4)
        assert shapely.LineString(path).within(water.water)


def test_different_seeds_give_different_layouts():
    assert not np.allclose(SCENARIO.layout(0).start, SCENARIO.layout(1).start)


# ---------------------------------------------------------------------- metrics
def test_wall_hits_agree_with_shapely():
    field = SCENARIO.canal
    rng = np.random.default_rng(0)
    # poses around the west bridge's piers (x 28..34, the channel narrows to y 47..53)
    poses = np.column_stack([rng.uniform(25, 37, 400), rng.uniform(45, 55, 400), rng.uniform(-np.pi, np.pi, 400)])
    hits = wall_hits(field, poses[:, None])[:, 0]
    exact = shapely.intersects(field.land, shapely.polygons(hull_corners(poses)))
    np.testing.assert_array_equal(hits, exact)
    assert 20 < hits.sum() < 380  # both outcomes occur


def test_a_clean_run_is_a_success_with_time_and_distance():
    n = 101
    tracks = [_line([10, 50], [30, 50], n, 0.0), _line([120, 48], [100, 48], n, np.pi),
              _line([68, 10], [68, 30], n, np.pi / 2), _line([110, 52], [90, 52], n, np.pi)]
    goals = np.array([[30, 50], [100, 48], [68, 30], [90, 52]], float)
    m = SCENARIO.metrics(_record(_states(tracks), goals))
    assert m["success"] and m["arrived"] and not m["collision"] and not m["deadlock"]
    assert m["arrived_count"] == 4
    # first within 1 m of the goal: 19 m of 20 covered, at step 95 (0.2 m per step)
    assert m["time_to_arrival"] == pytest.approx(9.5, abs=0.11)
    assert m["distance_travelled"] == pytest.approx(19.0, abs=0.21)
    assert not m["rule_violation"]


def test_overlapping_hulls_are_a_vessel_collision():
    n = 21
    tracks = [_line([60, 50], [70, 50], n, 0.0), _line([80, 50], [70.5, 50], n, np.pi),
              _line([68, 10], [68, 12], n, np.pi / 2), _line([110, 52], [108, 52], n, np.pi)]
    goals = np.array([[90, 50], [40, 50], [68, 30], [90, 52]], float)
    m = SCENARIO.metrics(_record(_states(tracks), goals))
    assert m["vessel_collision"] and m["collision"] and not m["wall_collision"]
    assert not m["success"] and not m["deadlock"]


def test_touching_a_quay_is_a_wall_collision():
    n = 21
    # vessel 0 sails into the north quay of the main canal (y = 56)
    tracks = [_line([90, 52], [90, 55.9], n, np.pi / 2), _line([120, 48], [118, 48], n, np.pi),
              _line([68, 10], [68, 12], n, np.pi / 2), _line([110, 50], [108, 50], n, np.pi)]
    goals = np.array([[90, 40], [40, 50], [68, 30], [90, 52]], float)
    m = SCENARIO.metrics(_record(_states(tracks), goals))
    assert m["wall_collision"] and m["collision"] and not m["vessel_collision"]
    assert m["min_wall_clearance"] < 0.2


def test_the_time_limit_without_collision_is_a_deadlock():
    sc = CanalScenario(num_steps=50)
    n = 51
    tracks = [_line([20, 50], [21, 50], n, 0.0), _line([120, 48], [119, 48], n, np.pi),
              _line([68, 10], [68, 11], n, np.pi / 2), _line([110, 52], [109, 52], n, np.pi)]
    goals = np.array([[90, 50], [40, 50], [68, 30], [90, 52]], float)
    m = sc.metrics(_record(_states(tracks), goals))
    assert m["deadlock"] and not m["success"] and not m["collision"] and m["arrived_count"] == 0
    assert math.isnan(m["time_to_arrival"]) and math.isnan(m["distance_travelled"])
    shorter = sc.metrics(_record(_states([t[:30] for t in tracks]), goals))  # stopped before the limit: not a deadlock
    assert not shorter["deadlock"]


def _pair(i_track, j_track):
    return _states([i_track, j_track])


def test_give_way_violation_when_crossing_ahead_of_the_vessel_with_priority():
    # j sails +y along x = 0 from y = -10; i crosses x = 0 from left to right at y = -7 (3 m ahead of j)
    n = 11
    j = _line([0, -10], [0, -9], n, np.pi / 2)
    ahead = _pair(_line([-1, -7], [1, -7], n, 0.0), j)
    priority = np.zeros((n - 1, 2, 2))
    priority[:, 0, 1] = 1.0  # j has the right of way over i
    assert give_way_violations(ahead, priority)[:, 0, 1].any()
    assert not give_way_violations(ahead, np.zeros_like(priority)).any()  # no priority, no violation
    far = _pair(_line([-1, 0], [1, 0], n, 0.0), j)  # 9-10 m ahead: beyond the 6 m
    assert not give_way_violations(far, priority).any()
    behind = _pair(_line([-1, -12], [1, -12], n, 0.0), j)  # behind j
    assert not give_way_violations(behind, priority).any()


# ---------------------------------------------------------------------- the learned ancillary's reference
def test_prediction_reference_follows_a_straight_prediction():
    # one vessel at the origin heading +x at 1 m/s; the prediction continues at 1 m/s along +x
    x = jnp.asarray([0.0, 0.0, 0.0, 1.0, 0.0, 0.0], jnp.float32)
    t = np.arange(101) * roboat.DT
    predicted = jnp.asarray(np.stack([t, np.zeros_like(t)], -1)[None], jnp.float32)
    ref = np.asarray(vessels.prediction_reference(x, jnp.int32(0), predicted))[0]
    # feed-forward 1 m/s plus 0.5/s x 0.1 m position feedback; no sway, no turn
    np.testing.assert_allclose(ref, [1.05, 0.0, 0.0], atol=1e-5)
    # a prediction that has stopped 0.2 m ahead: no turn demanded, slow approach
    stopped = jnp.asarray(np.tile([[0.2, 0.0]], (101, 1))[None], jnp.float32)
    ref = np.asarray(vessels.prediction_reference(x, jnp.int32(5), stopped))[0]
    np.testing.assert_allclose(ref, [0.1, 0.0, 0.0], atol=1e-5)
    # a prediction to the left: a positive (port) yaw-rate reference, clipped
    left = jnp.asarray(np.stack([np.zeros_like(t), t], -1)[None], jnp.float32)
    ref = np.asarray(vessels.prediction_reference(x, jnp.int32(0), left))[0]
    assert ref[2] == pytest.approx(vessels.R_MAX)


# ---------------------------------------------------------------------- the others' goals
def test_an_estimated_goal_on_land_steps_back_to_the_first_free_point():
    from biased_mppi.paper.scenarios import ia_mppi

    free = lambda p: p[1] < 5.0  # noqa: E731  land from y = 5 on
    position = jnp.asarray([0.0, 0.0], jnp.float32)
    inside = np.asarray(ia_mppi.step_back(position, jnp.asarray([0.0, 8.0], jnp.float32), free, points=33))
    # candidates every 0.25 m along the line; the first free one from the goal back is y = 4.75
    np.testing.assert_allclose(inside, [0.0, 4.75], atol=1e-5)
    free_goal = jnp.asarray([3.0, 4.0], jnp.float32)
    np.testing.assert_array_equal(np.asarray(ia_mppi.step_back(position, free_goal, free)), free_goal)
    blocked = np.asarray(ia_mppi.step_back(position, free_goal, lambda p: p[0] > 100.0))
    np.testing.assert_array_equal(blocked, position)  # nothing free: the vessel's own position


def test_the_canal_planners_step_estimated_goals_back_off_land():
    from biased_mppi.paper.scenarios import ia_mppi

    # vessel 1 sails at 2 m/s straight at the north quay of the main canal (y = 56) from y = 50: its
    # constant-velocity goal (10 m clip) lies on land; vessel 0 is the ego.
    x = np.zeros((4, 6), np.float32)
    x[0, :2], x[2, :2], x[3, :2] = (20.0, 50.0), (68.0, 20.0), (110.0, 50.0)
    x[1, :3], x[1, 3] = (90.0, 50.0, np.pi / 2), 2.0
    goals = jnp.asarray(np.tile([[30.0, 50.0]], (4, 1)), jnp.float32)
    plain = np.asarray(ia_mppi.estimate_goals(jnp.asarray(x.ravel()), goals, 0, 100, clip=10.0))
    assert SCENARIO.canal.signed_distance(plain[1:2])[0] < 0  # on land
    stepped = np.asarray(ia_mppi.estimate_goals(jnp.asarray(x.ravel()), goals, 0, 100, clip=10.0, free=SCENARIO.free()))
    np.testing.assert_allclose(stepped[1, 0], 90.0, atol=1e-4)  # still on the line of its course
    clearance = SCENARIO.canal.signed_distance(stepped[1:2])[0]
    assert canal.WALL_CLEARANCE - 0.1 < clearance < canal.WALL_CLEARANCE + 0.5  # the first free point back
    np.testing.assert_array_equal(stepped[[0, 2, 3]], plain[[0, 2, 3]])  # free estimates and the ego's goal unchanged


# ---------------------------------------------------------------------- a short episode
def test_a_short_seeded_episode_runs_and_is_deterministic():
    # planners vmapped: the form compiles faster than the default (unrolled) and plans the same up to float
    # rounding (tests/core/test_multiagent.py; test_vessel_base checks which form each option asks for)
    sc = CanalScenario(num_steps=30, chunk=15, horizon=20, planners="vmap")
    _, run = sc.episode_fn("biased", 16, record_plans=True)
    rec = run(3)
    assert rec.states.shape == (31, 24) and np.isfinite(rec.states).all()
    assert rec.predicted.shape == (30, 4, 21, 2) and np.isfinite(rec.predicted).all()
    # two stages: five ancillary joint samples, the previous plan, the recombined samples
    assert rec.shares.shape[-1] == 5 + 2
    np.testing.assert_allclose(rec.shares.sum(-1), 1.0, atol=1e-4)
    assert rec.own_shares.shape == (30, 4, 5 + 2)  # each planner's own vessel: the five, the plan, Gaussian
    np.testing.assert_allclose(rec.own_shares.sum(-1), 1.0, atol=1e-4)
    assert np.all(np.abs(rec.controls) <= roboat.F_MAX + 1e-5)
    # the vessels set off towards their goals (3 s from rest)
    s = rec.states.reshape(31, 4, 6)
    assert (s[-1, :, 3] > 0.2).all()
    m = sc.metrics(rec)
    assert m["deadlock"] and not m["collision"] and not m["success"]  # the 3 s limit, nobody there yet
    assert m["branches"] == ["-".join(b) for b in sc.layout(3).branches]
    assert set(m["shares"]) == set(rec.source_names) and set(m["own_shares"]) == set(rec.own_source_names)
    np.testing.assert_allclose(sum(m["shares"].values()), 1.0, atol=1e-4)
    again = run(3)
    np.testing.assert_array_equal(rec.states, again.states)

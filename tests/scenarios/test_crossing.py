"""IA-MPPI's cost terms and goal estimation, the crossing metrics, and a short seeded episode."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.paper.scenarios import crossing, ia_mppi
from biased_mppi.paper.scenarios.crossing import CrossingScenario
from biased_mppi.paper.scenarios.vessel_base import hulls_overlap

PI = np.pi


def _joint(*vessels):
    """Joint state [A*6] from (x, y, psi, u[, v, r]) tuples."""
    out = []
    for v in vessels:
        v = list(v) + [0.0] * (6 - len(v))
        out += v
    return jnp.asarray(out, jnp.float32)


def _params(x, goals=None, priority=None, start=None):
    a = x.shape[0] // 6
    s = np.asarray(start if start is not None else x).reshape(a, 6)
    goals = np.zeros((a, 2)) if goals is None else np.asarray(goals)
    priority = np.zeros((a, a)) if priority is None else np.asarray(priority)
    return ia_mppi.PlannerParams(goals=jnp.asarray(goals, jnp.float32), priority=jnp.asarray(priority, jnp.float32),
                                 course=jnp.asarray(s[:, 2], jnp.float32), positions=jnp.asarray(s[:, :2], jnp.float32),
                                 ego=jnp.int32(0))


def _terms(x, params):
    return {k: float(v) for k, v in ia_mppi.cost_terms(x, params, x.shape[0] // 6).items()}


# ---------------------------------------------------------------------- rule terms
def test_collision_term_counts_pairs_closer_than_the_radius():
    r = ia_mppi.RuleGeometry().collision_radius
    near = _joint((0, 0, 0, 1), (r - 0.1, 0, PI, 1))
    far = _joint((0, 0, 0, 1), (r + 0.1, 0, PI, 1))
    assert _terms(near, _params(near))["collision"] == 1.0
    assert _terms(far, _params(far))["collision"] == 0.0


def test_contact_term_never_misses_touching_hulls_and_flags_none_far_apart():
    # Random relative poses (shapely's exact rectangles as the reference): every overlap is flagged, and a
    # flagged pair is less than 2 x 0.093 m apart (the two-circle cover's distance from its hull).
    from shapely import affinity, geometry

    from biased_mppi.models import roboat

    rng = np.random.default_rng(0)
    n = 3000
    psi_a = rng.uniform(-PI, PI, n)
    other = np.column_stack([rng.uniform(-1.3, 1.3, (n, 2)), rng.uniform(-PI, PI, n)])
    zero = jnp.zeros(n, jnp.float32)

    def vessels(x, y, psi):
        x, y, psi = (jnp.asarray(v, jnp.float32) for v in (x, y, psi))
        return ia_mppi._Vessel(x, y, psi, zero, zero, zero, jnp.cos(psi), jnp.sin(psi))

    flagged = np.asarray(ia_mppi.hulls_touch(vessels(np.zeros(n), np.zeros(n), psi_a), vessels(*other.T)))
    box = geometry.box(-roboat.LENGTH / 2, -roboat.WIDTH / 2, roboat.LENGTH / 2, roboat.WIDTH / 2)

    def hull(x, y, psi):
        return affinity.translate(affinity.rotate(box, psi, origin=(0, 0), use_radians=True), x, y)

    gap = np.array([hull(0, 0, pa).distance(hull(*o)) for pa, o in zip(psi_a, other)])
    margin = 2 * (ia_mppi.CONTACT_RADIUS - roboat.WIDTH / 2)
    assert np.all(flagged[gap == 0.0])
    assert np.all(gap[flagged] < margin + 1e-5)
    assert 0 < np.sum(gap == 0.0) < n and np.sum(~flagged) > 0


def test_the_waiting_variant_charges_speed_only_above_the_reference():
    weights, _ = ia_mppi.cost_variant("waiting")
    assert weights.speed == 0.0 and weights.overspeed > 0.0
    still = _joint((0, 0, 0, 0.0))
    fast = _joint((0, 0, 0, ia_mppi.V_CRUISE + 0.5))
    goal = [[20.0, 0.0]]
    assert _terms(still, _params(still, goal))["overspeed"] == 0.0
    assert _terms(fast, _params(fast, goal))["overspeed"] == pytest.approx(0.25, rel=1e-5)
    assert _terms(still, _params(still, goal))["speed"] == pytest.approx(ia_mppi.V_CRUISE**2, rel=1e-5)


def test_head_on_term_fires_with_the_other_on_starboard_and_not_on_port():
    # Meeting head-on, j 1 m ahead and 1.5 m to i's right (starboard): both see the other on starboard.
    wrong = _joint((0, 0, 0, 1.0), (1.0, -1.5, PI, 1.0))
    right = _joint((0, 0, 0, 1.0), (1.0, 1.5, PI, 1.0))  # its mirror image: port to port, as the rule wants
    assert _terms(wrong, _params(wrong))["head_on"] == 2.0
    assert _terms(right, _params(right))["head_on"] == 0.0
    # Not head-on (same heading) or not moving: silent.
    same = _joint((0, 0, 0, 1.0), (1.0, -1.5, 0.0, 1.0))
    still = _joint((0, 0, 0, 0.0), (1.0, -1.5, PI, 0.0))
    assert _terms(same, _params(same))["head_on"] == 0.0
    assert _terms(still, _params(still))["head_on"] == 0.0


def test_right_of_way_goes_to_the_vessel_on_the_right_and_swaps_in_the_mirror():
    # Vessel 1 comes from vessel 0's front-right, heading north across its bow: it has the right of way.
    x = _joint((0, 0, 0, 1.0), (5, -5, PI / 2, 1.0))
    np.testing.assert_array_equal(np.asarray(ia_mppi.right_of_way(x)), [[0, 1], [0, 0]])
    # Mirror image (from the front-left, heading south): now vessel 0 is on vessel 1's right.
    x = _joint((0, 0, 0, 1.0), (5, 5, -PI / 2, 1.0))
    np.testing.assert_array_equal(np.asarray(ia_mppi.right_of_way(x)), [[0, 0], [1, 0]])
    # Out of range, or the vessel on the right at rest: no priority.
    far = _joint((0, 0, 0, 1.0), (9, -9, PI / 2, 1.0))
    rest = _joint((0, 0, 0, 1.0), (5, -5, PI / 2, 0.0))
    assert not np.asarray(ia_mppi.right_of_way(far)).any()
    assert not np.asarray(ia_mppi.right_of_way(rest)).any()


def test_the_right_of_way_is_held_until_the_stand_on_vessel_has_crossed():
    held = jnp.asarray([[0, 1], [0, 0]], jnp.float32)
    abeam = _joint((0, 0, 0, 0.0), (0, -3, PI / 2, 1.0))  # no longer front-right: right_of_way drops it
    assert not np.asarray(ia_mppi.right_of_way(abeam)).any()
    np.testing.assert_array_equal(np.asarray(ia_mppi.hold_right_of_way(held, abeam)), held)
    crossed = _joint((0, 0, 0, 0.0), (0.5, 2, PI / 2, 1.0))  # now on vessel 0's port side: released
    assert not np.asarray(ia_mppi.hold_right_of_way(held, crossed)).any()
    # Nothing held and nothing new: nothing.
    assert not np.asarray(ia_mppi.hold_right_of_way(jnp.zeros((2, 2)), abeam)).any()


def test_give_way_term_fires_when_crossing_ahead_and_not_when_waiting_or_behind():
    start = _joint((-3, 0, 0, 1.0), (0, -5, PI / 2, 1.0))  # vessel 0 west of vessel 1's path (x = 0)
    prio = [[0, 1], [0, 0]]
    ahead = _joint((1, 0, 0, 1.0), (0, -5, PI / 2, 1.0))  # crossed to the east, 5 m ahead of vessel 1
    waiting = _joint((-1, 0, 0, 1.0), (0, -5, PI / 2, 1.0))  # its mirror image across the path
    behind = _joint((1, -7, 0, 1.0), (0, -5, PI / 2, 1.0))  # crossed behind vessel 1
    assert _terms(ahead, _params(ahead, priority=prio, start=start))["give_way"] == 1.0
    assert _terms(waiting, _params(waiting, priority=prio, start=start))["give_way"] == 0.0
    assert _terms(behind, _params(behind, priority=prio, start=start))["give_way"] == 0.0
    # Without the priority flag the same crossing is free.
    assert _terms(ahead, _params(ahead, start=start))["give_way"] == 0.0


def test_stand_on_vessel_is_charged_for_leaving_its_course():
    start = _joint((-3, 0, 0, 1.0), (0, -5, PI / 2, 1.0))
    prio = [[0, 1], [0, 0]]
    turned = _joint((-3, 0, 0, 1.0), (0, -5, PI / 2 + 0.3, 1.0))
    kept = _joint((-3, 0, 0.3, 1.0), (0, -5, PI / 2, 1.0))  # the give-way vessel turning is free
    assert _terms(turned, _params(turned, priority=prio, start=start))["stand_on"] == pytest.approx(0.09, rel=1e-4)
    assert _terms(kept, _params(kept, priority=prio, start=start))["stand_on"] == 0.0


def test_per_vessel_terms_on_a_hand_made_state():
    x = _joint((0, 0, PI / 2, -0.5, 0.2, 0.1))  # goal 4 m east, heading north, reversing
    t = _terms(x, _params(x, goals=[[4.0, 0.0]]))
    assert t["goal"] == pytest.approx(4.0)
    assert t["backward"] == pytest.approx(0.5)
    assert t["velocity"] == pytest.approx(0.29, rel=1e-5)
    assert t["yaw_rate"] == pytest.approx(0.01, rel=1e-5)
    assert t["speed"] == pytest.approx((-0.5 - ia_mppi.V_CRUISE) ** 2, rel=1e-5)
    assert t["sway"] == pytest.approx(0.04, rel=1e-5)
    assert t["heading"] == pytest.approx(2.0, abs=1e-5)  # 90 degrees off: 2 (1 - cos)
    w = ia_mppi.CostWeights()
    expected = sum(getattr(w, k) * v for k, v in t.items())
    got = float(ia_mppi.running_cost(1)(x, None, 0, _params(x, goals=[[4.0, 0.0]])))
    assert got == pytest.approx(expected, rel=1e-5)


# ---------------------------------------------------------------------- goal estimation
def test_constant_velocity_goal_estimation_with_the_clip():
    true_goals = np.array([[8.0, 8.0], [-8.0, -8.0], [0.0, 0.0]])
    x = _joint((0, 0, 0, 1.0),  # the ego: keeps its true goal
               (1, 2, PI / 2, 0.05, 0.0, 0.0),  # slow, heading north: 0.05 m/s x 10 s = 0.5 m ahead
               (3, 3, 0.0, 0.0, 2.0, 0.0))  # sway 2 m/s to port (north) -> 20 m, clipped
    clip = ia_mppi.RuleGeometry().goal_clip
    goals = np.asarray(ia_mppi.estimate_goals(x, true_goals, 0, horizon=100, clip=clip))
    np.testing.assert_allclose(goals[0], [8.0, 8.0])
    np.testing.assert_allclose(goals[1], [1.0, 2.5], atol=1e-5)
    np.testing.assert_allclose(goals[2], [3.0, 3.0 + clip], atol=1e-4)
    # A vessel at rest is expected to stay; another ego gets its own true goal.
    rest = _joint((0, 0, 0), (5, 5, 1.0))
    goals = np.asarray(ia_mppi.estimate_goals(rest, true_goals[:2], 1, horizon=100, clip=3.0))
    np.testing.assert_allclose(goals, [[0, 0], [-8, -8]], atol=1e-6)
    # The 3 m clip of the authors' code.
    goals = np.asarray(ia_mppi.estimate_goals(x, true_goals, 0, horizon=100, clip=3.0))
    np.testing.assert_allclose(goals[2], [3.0, 6.0], atol=1e-4)


# ---------------------------------------------------------------------- metrics
def test_hull_overlap_geometry():
    assert not hulls_overlap([0, 0, 0], [0, 0.5, 0])  # side by side, 0.05 m gap
    assert hulls_overlap([0, 0, 0], [0, 0.4, 0])
    assert not hulls_overlap([0, 0, 0], [0.95, 0, 0])  # bow to stern
    assert hulls_overlap([0, 0, 0], [0.85, 0, 0])
    assert hulls_overlap([0, 0, 0], [0.6, 0, PI / 2])  # T: the bow touches the other's side
    assert not hulls_overlap([0, 0, 0], [0.7, 0, PI / 2])


def _straight(start, goal, t_start, speed, n, dt=0.1):
    """Poses [n + 1, 3] along start -> goal at constant speed from t_start on, at rest before."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    direction = (goal - start) / np.linalg.norm(goal - start)
    t = np.arange(n + 1) * dt
    s = np.clip((t - t_start) * speed, 0.0, np.linalg.norm(goal - start))
    pos = start + s[:, None] * direction
    psi = np.full(n + 1, np.arctan2(direction[1], direction[0]))
    return np.column_stack([pos, psi, np.zeros((n + 1, 3))])


def _episode(t_give_way, t_stand_on, n=200):
    """A hand-made run (no fallbacks): both vessels along their nominal paths at 1.7 m/s."""
    gw = _straight(crossing.NOMINAL_STARTS[0, :2], crossing.GOALS[0], t_give_way, 1.7, n)
    so = _straight(crossing.NOMINAL_STARTS[1, :2], crossing.GOALS[1], t_stand_on, 1.7, n)
    states = np.concatenate([gw, so], axis=1)
    return crossing.CrossingRecord(states=states, controls=np.zeros((n, 8)), planned_states=None,
                                   estimated_goals=None, priority=None, shares=None, eta=None,
                                   fallback=np.zeros((n, 2), bool))


def test_metrics_when_the_stand_on_vessel_passes_first():
    sc = CrossingScenario()
    m = sc.metrics(_episode(t_give_way=3.0, t_stand_on=0.0))
    assert not m["collision"] and not m["rule_violation"] and m["stand_on_first"]
    assert m["arrived"] and m["success"]
    # The give-way vessel arrives last: it starts 3 s late and needs (17 - 0.5) / 1.7 s.
    assert m["time_to_arrival"] == pytest.approx(3.0 + 16.5 / 1.7, abs=0.11)
    assert m["distance_travelled"] == pytest.approx(16.5, abs=0.2)
    # They pass 3 s * 1.7 m/s behind each other's sterns... at best sqrt(2) * 5.1 / 2 apart.
    assert m["min_distance"] == pytest.approx(5.1 / math.sqrt(2), abs=0.05)


def test_metrics_flag_a_give_way_vessel_crossing_ahead_and_a_collision():
    sc = CrossingScenario()
    m = sc.metrics(_episode(t_give_way=0.0, t_stand_on=2.0))  # give-way vessel goes first, 3.4 m ahead
    assert m["give_way_violation"] and m["rule_violation"] and not m["stand_on_first"]
    assert not m["collision"] and m["success"]  # a violation alone is still a successful run
    m = sc.metrics(_episode(t_give_way=0.0, t_stand_on=0.0))  # both at the intersection at once
    assert m["collision"] and not m["success"] and m["min_distance"] < 0.1
    assert not m["head_on_violation"]
    # Never arriving: no time, no distance.
    m = sc.metrics(_episode(0.0, 1e3, n=50))
    assert not m["arrived"] and math.isnan(m["time_to_arrival"]) and math.isnan(m["distance_travelled"])


def test_starts_depend_on_the_seed_only():
    sc = CrossingScenario()
    a, b, c = sc.start(3), sc.start(3), sc.start(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    s = a.reshape(2, 6)
    assert np.all(s[:, 3:] == 0.0)  # at rest
    assert np.all(np.abs(s[:, :2] - crossing.NOMINAL_STARTS[:, :2]).max(axis=1) <= 1.0)


# ---------------------------------------------------------------------- end to end
def test_a_short_seeded_biased_episode_runs_end_to_end():
    sc = CrossingScenario(num_steps=40, chunk=20)
    ctrl, run = sc.episode_fn("biased", 32, record_plans=True)
    rec = run(0)
    assert rec.states.shape == (41, 12) and rec.controls.shape == (40, 8)
    assert rec.planned_states.shape == (40, 2, 101, 12)
    assert np.all(np.abs(rec.controls) <= 6.0 + 1e-6)
    # Both vessels set off towards the intersection and each planner's own plan starts at the state.
    s = rec.states.reshape(41, 2, 6)
    assert s[-1, 0, 0] - s[0, 0, 0] > 0.5 and s[-1, 1, 1] - s[0, 1, 1] > 0.5
    np.testing.assert_allclose(rec.planned_states[:, 0, 0], rec.states[:-1], atol=1e-5)
    np.testing.assert_array_equal(rec.shares.shape, (40, 2, len(ctrl.source_names)))
    m = sc.metrics(rec)
    assert not m["collision"] and m["fallbacks"] == 0 and m["steps"] == 40
    again = run(0)
    np.testing.assert_array_equal(again.states, rec.states)  # same seed, same run


def test_the_planners_follow_local_goals_on_straight_global_paths():
    # A short lookahead makes the local goal visibly move along the path as the vessels advance.
    sc = CrossingScenario(num_steps=60, chunk=30, lookahead=4.0)
    x0 = sc.start(1)
    paths = sc.paths(x0)
    start = x0.reshape(2, 6)[:, :2]
    np.testing.assert_allclose(paths[:, 0], start, atol=1e-5)
    np.testing.assert_allclose(paths[:, -1], crossing.GOALS, atol=1e-5)
    for a in range(2):  # straight: every point on the start-goal line, in order
        d = (crossing.GOALS[a] - start[a]) / np.linalg.norm(crossing.GOALS[a] - start[a])
        rel = paths[a] - start[a]
        np.testing.assert_allclose(rel[:, 0] * d[1] - rel[:, 1] * d[0], 0.0, atol=1e-4)
        assert np.all(np.diff(rel @ d) >= -1e-6)
    _, run = sc.episode_fn("ia-mppi", 64)
    rec = run(1)
    own = rec.estimated_goals[:, np.arange(2), np.arange(2)]  # [N, A, 2]: each planner's own (true) goal
    for k in (0, len(own) - 1):
        pos = rec.states[k].reshape(2, 6)[:, :2]
        for a in range(2):
            nearest = paths[a][np.argmin(np.linalg.norm(paths[a] - pos[a], axis=1))]
            # 4 m further along the path than the path point nearest the vessel
            assert abs(np.linalg.norm(own[k, a] - nearest) - 4.0) < 1e-3
    travelled = np.linalg.norm(rec.states[-2].reshape(2, 6)[0, :2] - start[0])
    assert travelled > 1.0 and abs(np.linalg.norm(own[-1, 0] - own[0, 0]) - travelled) < 0.6  # moved with it
    assert CrossingScenario(lookahead=4.0).describe("ia-mppi", 16)["lookahead"] == 4.0

"""The geometry both vessel scenarios (crossing, canal) use for their metrics, on hand-made poses, and
the options they share (how Biased-IA-MPPI's trackers start a plan)."""

import types

import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.experiments.campaign import settings_conflict
from biased_mppi.experiments.contract import RunSpec
from biased_mppi.paper.scenarios import canal, crossing, vessel_base


def test_poses_and_the_non_finite_cut():
    states = np.zeros((4, 12))
    states[:, 0] = [0, 1, 2, 3]
    states[:, 8] = 0.5  # vessel 1's heading
    pose = vessel_base.poses(states)
    assert pose.shape == (4, 2, 3) and pose[2, 0, 0] == 2 and pose[0, 1, 2] == 0.5
    assert vessel_base.finite_prefix(pose) == (True, 4)
    pose[2, 1, 1] = np.nan
    assert vessel_base.finite_prefix(pose) == (False, 2)
    pose[0, 0, 0] = np.inf
    assert vessel_base.finite_prefix(pose) == (False, 1)  # at least one instant is kept


def test_interpolation_hits_and_distances():
    pose = np.array([[[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]], [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]])
    fine = vessel_base.interpolate_poses(pose, 4)
    assert fine.shape == (5, 2, 3)
    np.testing.assert_allclose(fine[:, 0, 0], [0, 0.25, 0.5, 0.75, 1.0])
    # centres 1 m apart at the end: 0.90 m hulls bow to stern do not touch; 0.8 m apart they do
    assert not vessel_base.vessel_hits(fine).any()
    assert vessel_base.vessel_hits(np.array([[[0.0, 0, 0], [0.8, 0, 0]]])).all()
    assert abs(vessel_base.min_pair_distance(fine) - 1.0) < 1e-12
    assert abs(vessel_base.path_length(np.array([[0.0, 0], [3, 4], [3, 5]])) - 6.0) < 1e-12
    corners = vessel_base.hull_corners(np.array([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(np.abs(corners[:4]).max(axis=0), [0.225, 0.45], atol=1e-12)


def test_both_scenarios_measure_with_the_shared_geometry():
    # The crossing's and the canal's metrics call the shared functions (one definition of a collision).
    assert crossing.hulls_overlap is vessel_base.hulls_overlap
    assert canal.vessel_hits is vessel_base.vessel_hits and canal.hull_corners is vessel_base.hull_corners


# ---------------------------------------------------------------------- the trackers' start
def _first_tracker_states(scenario, method="biased"):
    """The tracker states [nk] Braking and Go-to-Goal (and the learned one) start with for vessel 0 of
    a scenario's planner, sailing at 1.4 m/s towards a goal ahead."""
    s0 = jnp.asarray([0, 0, 0, 1.4, 0, 0], jnp.float32)
    params = types.SimpleNamespace(goals=jnp.asarray([[20.0, 0.0]] * 4, jnp.float32),
                                   predicted=jnp.zeros((4, scenario.horizon + 1, 2), jnp.float32))
    return [np.asarray(a.init(s0, jnp.int32(0), params)) for a in scenario.ancillary(method)
            if getattr(a, "stateful", False)]


@pytest.mark.parametrize("make", [crossing.CrossingScenario, canal.CanalScenario])
def test_the_trackers_start_from_the_motion_or_from_rest_as_asked(make):
    # Both start them from the motion by default (the Tables' reruns); either start is asked for by name.
    assert make().tracker_start == "motion"
    rest, motion = make(tracker_start="rest"), make(tracker_start="motion")
    trackers = 3 if make is canal.CanalScenario else 2  # braking, go_to_goal (and the learned one)
    started = _first_tracker_states(motion)
    assert len(started) == trackers and all(np.abs(xc).max() > 0.5 for xc in started)
    stopped = _first_tracker_states(rest)
    assert len(stopped) == trackers and all(np.all(xc == 0.0) for xc in stopped)
    # what ran is recorded for the methods that have trackers when it is not the start every older run had
    assert motion.describe("biased", 16)["tracker_start"] == "motion"
    assert "tracker_start" not in rest.describe("biased", 16)
    assert "tracker_start" not in motion.describe("ia-mppi", 16)
    with pytest.raises(ValueError, match="rest"):
        make(tracker_start="cold")


def test_runs_made_before_the_tracker_start_existed_mix_only_with_rest():
    # A folder of runs from before (their config has no tracker_start: their trackers started from rest)
    # resumes with rest and is refused for Biased-IA-MPPI with motion; its IA-MPPI runs stay compatible.
    rest, motion = crossing.CrossingScenario(tracker_start="rest"), crossing.CrossingScenario(tracker_start="motion")
    old = {m: rest.describe(m, 16) for m in ("biased", "ia-mppi")}
    store = types.SimpleNamespace(rows=[{"method": m, "config": old[m]} for m in old])
    assert settings_conflict(store, rest, [RunSpec("crossing", "biased", 16, 0)]) is None
    why = settings_conflict(store, motion, [RunSpec("crossing", "biased", 16, 0)])
    assert why and "tracker_start" in why
    assert settings_conflict(store, motion, [RunSpec("crossing", "ia-mppi", 16, 0)]) is None


def test_the_slow_down_ramp_follows_the_cost_variant_in_the_cost_and_in_go_to_goal():
    from biased_mppi.ancillary import vessels
    from biased_mppi.models import roboat
    from biased_mppi.paper.scenarios import ia_mppi

    # 2 m from the goal: inside the old 3 m ramp (1.2 m/s), outside the paper's 1 m one (full speed)
    x = jnp.zeros((roboat.STATE_DIM,))
    goal = jnp.asarray([[2.0, 0.0]])
    for radius, expected in ((3.0, 1.2), (1.0, vessels.V_GOAL)):
        ref = vessels.goal_reference(x, goal, slow_radius=radius)
        np.testing.assert_allclose(float(ref[0, 0]), expected, rtol=1e-6)
        # the speed cost's reference: sailing at that speed is not charged
        moving = ia_mppi.split(x.at[3].set(expected), 1)[0]
        terms = ia_mppi.vessel_terms(moving, goal[0], ia_mppi.RuleGeometry(slow_radius=radius))
        assert float(terms["speed"]) < 1e-9 and float(terms["overspeed"]) < 1e-9
    _, geometry = ia_mppi.cost_variant("hulls")
    assert geometry.slow_radius == 1.0 and ia_mppi.cost_variant("ours")[1].slow_radius == 3.0
    # recorded only where it differs from what the committed folders ran (3 m)
    assert crossing.CrossingScenario(costs="hulls").describe_costs()["geometry"]["slow_radius"] == 1.0
    assert "slow_radius" not in crossing.CrossingScenario(costs="ours").describe_costs()["geometry"]
    # the scenario hands its ramp to Go-to-Goal: its first reference from 2 m out is at full speed
    scen = crossing.CrossingScenario(costs="hulls", tracker_start="motion")
    recipe = vessel_base.ancillary_recipe("joint", 2, slow_radius=1.0)
    assert len(recipe) == 4 and recipe[-1].keywords["slow_radius"] == 1.0
    assert len(scen.ancillary("biased")) == 4


@pytest.mark.parametrize("make", [crossing.CrossingScenario, canal.CanalScenario])
def test_the_planners_option_picks_the_form_plan_all_runs(make, monkeypatch):
    # plan_all's forms plan the same up to float rounding (tests/core/test_multiagent.py); here: each scenario's
    # episode asks plan_all for the form its option names, while its episode is traced
    from biased_mppi.paper.scenarios import ia_mppi

    asked = []

    def spy(*args, unroll=False, **kwargs):
        asked.append(unroll)
        raise RuntimeError("traced far enough")

    monkeypatch.setattr(ia_mppi, "plan_all", spy)
    for form, unroll in (("vmap", False), ("unrolled", True)):
        with pytest.raises(RuntimeError, match="far enough"):
            make(planners=form, num_steps=4, chunk=2, horizon=20).episode_fn("ia-mppi", 16)[1](0)
        assert asked.pop() is unroll
    unrolled = crossing.CrossingScenario(planners="unrolled")
    vmapped = crossing.CrossingScenario(planners="vmap")
    assert unrolled.describe("ia-mppi", 32)["planners"] == "unrolled"
    assert "planners" not in vmapped.describe("ia-mppi", 32)
    with pytest.raises(ValueError, match="unrolled"):
        crossing.CrossingScenario(planners="loop")

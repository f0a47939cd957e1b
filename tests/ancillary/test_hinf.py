"""The H-infinity velocity tracker: synthesis facts, a stable discrete loop, step tracking on the
nonlinear model with saturated thrusts, the bumpless start from the vessel's motion, and the vessel
ancillary controllers built on it."""

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.ancillary import hinf, vessels
from biased_mppi.models import roboat


@pytest.fixture(scope="module")
def tracker():
    return hinf.synthesize()


def _track(tracker, reference, s0=np.zeros(6), steps=100, xc0=None, model=roboat.NOMINAL):
    """Closed loop of one vessel (RK4 ``model``, thrusts clipped to +-6 N) tracking a constant reference
    from the tracker state xc0 [1, nk] (default zero): the states [steps, 6] (and with ``xc0`` given,
    also the thrusts [steps, 4] and the final tracker state)."""
    ref = jnp.asarray(reference, jnp.float32)

    def body(carry, _):
        s, xc = carry
        f, xc = hinf.tracker_update(tracker, xc, (ref - s[3:])[None])
        f = jnp.clip(f[0], -roboat.F_MAX, roboat.F_MAX)
        return (roboat.step(s, f, model), xc), (s, f)

    start = jnp.zeros((1, tracker.order), jnp.float32) if xc0 is None else jnp.asarray(xc0, jnp.float32)
    (_, xc), (states, thrusts) = jax.lax.scan(body, (jnp.asarray(s0, jnp.float32), start), None, length=steps)
    if xc0 is None:
        return np.asarray(states)
    return np.asarray(states), np.asarray(thrusts), np.asarray(xc)


def _rollout(policy, x, params, steps):
    """A joint closed loop under a stateful policy (thrusts clipped): (states [steps + 1, A*6], thrusts
    [steps, A*4]), as a planner's rollout of that ancillary runs."""
    dyn = roboat.joint_dynamics(x.shape[0] // 6)

    def body(carry, t):
        x, ps = carry
        f, ps = policy.policy(x, t, params, ps)
        f = jnp.clip(f, -roboat.F_MAX, roboat.F_MAX)
        x_next = dyn(x, f, None)
        return (x_next, ps), (x_next, f)

    _, (states, thrusts) = jax.lax.scan(body, (x, policy.init(x, params)), jnp.arange(steps, dtype=jnp.int32))
    return np.concatenate([np.asarray(x)[None], np.asarray(states)]), np.asarray(thrusts)


def _closed_loop(policy, x, params, steps):
    """A joint closed loop under a stateful policy (thrusts clipped): the final joint state."""
    return _rollout(policy, x, params, steps)[0][-1]


def _holding_thrust(nu):
    """The least-norm thrusts [..., 4] that hold the body velocities nu [..., 3]: B f = D nu."""
    p = roboat.NOMINAL
    return np.asarray(nu) @ (np.linalg.pinv(roboat.thrust_matrix(p)) @ np.diag([p.d11, p.d22, p.d33])).T


class _Straight:
    """Params of a vessel at the origin heading +x: a goal far ahead and a prediction at ``speed``."""

    def __init__(self, speed):
        self.goals = jnp.asarray([[100.0, 0.0]], jnp.float32)
        steps = np.arange(101)[:, None] * roboat.DT
        self.predicted = jnp.asarray(np.concatenate([speed * steps, 0 * steps], 1)[None], jnp.float32)


def test_synthesis_achieves_a_small_gamma_and_a_stable_discrete_loop(tracker):
    assert 1.0 < tracker.gamma < 1.6
    assert tracker.full_order == 6 and tracker.order == 5  # one spurious fast mode residualised
    assert np.all(np.abs(np.linalg.eigvals(tracker.Ad)) < 1.0)
    plant = control.c2d(hinf.velocity_plant(), roboat.DT, "zoh")
    controller = control.ss(tracker.Ad, tracker.Bd, tracker.Cd, tracker.Dd, roboat.DT)
    loop = control.feedback(plant * controller, np.eye(3))
    assert np.abs(loop.poles()).max() < 0.99


def test_residualisation_keeps_the_dc_gain_and_the_low_frequency_response():
    sys = control.ss([[-1.0, 0.0], [0.0, -1e6]], [[1.0], [1e6]], [[1.0, 2.0]], [[0.5]])
    red = hinf.residualize(sys)
    assert red.nstates == 1
    np.testing.assert_allclose(control.dcgain(red), control.dcgain(sys), rtol=1e-9)
    w = 1j * np.logspace(-2, 1, 20)
    np.testing.assert_allclose(red(w).ravel(), sys(w).ravel(), rtol=1e-4)


def test_tracks_a_surge_step_within_3_s(tracker):
    xs = _track(tracker, [1.0, 0.0, 0.0])
    t90 = np.argmax(xs[:, 3] > 0.9) * roboat.DT
    assert 0 < t90 <= 3.0
    assert abs(xs[-1, 3] - 1.0) < 0.08  # the leaky integrator leaves a few per cent
    np.testing.assert_allclose(xs[:, [4, 5]], 0.0, atol=1e-4)  # decoupled: no sway, no yaw


def test_tracks_yaw_rate_and_sway_steps(tracker):
    xs = _track(tracker, [0.0, 0.0, 0.5])
    assert np.argmax(xs[:, 5] > 0.45) * roboat.DT <= 2.0 and abs(xs[-1, 5] - 0.5) < 0.04
    xs = _track(tracker, [0.0, 0.4, 0.0])
    assert np.argmax(xs[:, 4] > 0.36) * roboat.DT <= 4.0 and abs(xs[-1, 4] - 0.4) < 0.04


# ---------------------------------------------------------------------- the start of a plan
@pytest.mark.parametrize("speed", [1.0, 1.4])
def test_at_steady_speed_on_a_straight_reference_the_first_thrust_holds_that_speed(speed):
    # The learned ancillary tracking a straight prediction at the vessel's own speed: 3.0 N per surge
    # thruster hold 1.0 m/s and 4.2 N hold 1.4 m/s (d11 u / 2); from rest the tracker proposed ~0.03 N.
    x = jnp.asarray([0, 0, 0, speed, 0, 0], jnp.float32)
    hold = roboat.NOMINAL.d11 * speed / 2
    for policy in (vessels.track_prediction(1), vessels.track_prediction(1, start="motion")):
        states, thrusts = _rollout(policy, x, _Straight(speed), 30)
        np.testing.assert_allclose(thrusts[0, :2], hold, rtol=0.05)
        assert np.abs(states[:, 3] - speed).max() < 0.05 * speed  # and its rollout keeps the speed
    _, thrusts = _rollout(vessels.track_prediction(1, start="rest"), x, _Straight(speed), 3)
    assert thrusts[0, :2].max() < 0.1 * hold  # the old start: far below


def test_the_motion_start_is_the_state_of_a_tracker_that_has_held_the_vessel(tracker):
    # Run the tracker from rest until the vessel is steady at 1.2 m/s surge, 0.2 rad/s yaw rate (60 s):
    # its state is then a steady state whose output holds the velocity, the one the start solves for
    # (on the design model: no Coriolis term, which would make the turn sway).
    ref = np.array([1.2, 0.0, 0.2])
    states, thrusts, xc = _track(tracker, ref, steps=600, xc0=np.zeros((1, tracker.order)),
                                 model=roboat.WITHOUT_CORIOLIS)
    s = states[-1]
    nu = s[3:]
    error = ref - nu
    np.testing.assert_allclose(thrusts[-1], _holding_thrust(nu), atol=2e-3)
    start = np.asarray(hinf.start_state(tracker, "motion", jnp.asarray(nu[None]), jnp.asarray(error[None])))
    np.testing.assert_allclose(start, xc, atol=2e-3)


def test_the_motion_start_outputs_the_holding_thrust_for_any_velocity_and_error(tracker):
    # Least squares with a zero residual: Cd, Dd and B^+ share their range (module docstring).
    rng = np.random.default_rng(0)
    nu = rng.uniform([-1.0, -0.5, -0.5], [2.0, 0.5, 0.5], (64, 3)).astype(np.float32)
    error = rng.uniform(-1.0, 1.0, (64, 3)).astype(np.float32)
    xc = hinf.start_state(tracker, "motion", jnp.asarray(nu), jnp.asarray(error))
    thrust, _ = hinf.tracker_update(tracker, xc, jnp.asarray(error))
    np.testing.assert_allclose(np.asarray(thrust), _holding_thrust(nu), atol=1e-4)
    rest = hinf.start_state(tracker, "rest", jnp.asarray(nu), jnp.asarray(error))
    np.testing.assert_array_equal(np.asarray(rest), 0.0)


@pytest.mark.parametrize("make", [vessels.go_to_goal, vessels.braking, vessels.track_prediction])
def test_every_tracker_ancillary_starts_from_the_motion_and_can_start_from_rest(make):
    # A vessel sailing at 1.4 m/s with a little sway and yaw: started from its motion, the first
    # thrusts hold its velocity (4.2 N per surge thruster); from rest they are the feedthrough Dd e0
    # alone (Go-to-Goal: 0.26 N, the audit's figure).
    x = jnp.asarray([0, 0, 0, 1.4, 0.05, 0.02], jnp.float32)
    params = _Straight(1.4)
    _, motion = _rollout(make(1), x, params, 3)
    np.testing.assert_allclose(motion[0], _holding_thrust([1.4, 0.05, 0.02]), atol=1e-3)
    _, rest = _rollout(make(1, start="rest"), x, params, 3)
    assert rest[0, :2].max() < 1.0
    with pytest.raises(ValueError, match="motion"):
        make(1, start="cold")


def test_go_to_goal_from_sailing_speed_accelerates_instead_of_slowing():
    # From 1.4 m/s towards a goal ahead (reference 1.8 m/s): from rest the proposal slowed the vessel to
    # 1.15 m/s; from the motion it never drops below the start and reaches 1.5 m/s within 1 s.
    x = jnp.asarray([0, 0, 0, 1.4, 0, 0], jnp.float32)
    states, thrusts = _rollout(vessels.go_to_goal(1), x, _Straight(1.4), 30)
    assert states[:, 3].min() >= 1.4 - 1e-3 and states[10, 3] > 1.5
    assert np.all(np.diff(thrusts[:3, 0]) > 0)  # rising from the holding thrust
    states, _ = _rollout(vessels.go_to_goal(1, start="rest"), x, _Straight(1.4), 30)
    assert states[:, 3].min() < 1.2


def test_from_the_motion_start_the_tracker_still_tracks_a_step(tracker):
    # Steady at 1.0 m/s, then a 0.5 m/s surge step. The leak settles 6 % short (at 0.94 x 1.5 = 1.41 m/s);
    # 90 % of that step (1.37 m/s) within 3 s (from rest, whose first thrusts are 0.3-1.5 N, it takes
    # ~6 s), no sway or yaw, no NaN.
    nu, ref = np.array([1.0, 0.0, 0.0]), np.array([1.5, 0.0, 0.0])
    target = nu[0] + 0.9 * (0.94 * ref[0] - nu[0])
    times = {}
    for start in hinf.STARTS:
        xc0 = hinf.start_state(tracker, start, jnp.asarray(nu[None], jnp.float32),
                               jnp.asarray((ref - nu)[None], jnp.float32))
        states, thrusts, _ = _track(tracker, ref, s0=np.r_[0, 0, 0, nu], steps=100, xc0=xc0,
                                    model=roboat.WITHOUT_CORIOLIS)
        assert np.all(np.isfinite(states)) and np.all(np.isfinite(thrusts))
        assert abs(states[-1, 3] / ref[0] - 1.0) < 0.08
        np.testing.assert_allclose(states[:, [4, 5]], 0.0, atol=1e-4)
        times[start] = np.argmax(states[:, 3] > target) * roboat.DT
    assert 0 < times["motion"] <= 3.0 and times["rest"] > times["motion"] + 2.0


def test_the_per_vessel_trackers_start_as_the_joint_ones():
    x = jnp.asarray([0, 0, 0, 1.4, 0.05, 0.02], jnp.float32)
    params = _Straight(1.4)
    for start in hinf.STARTS:
        for joint, per in ((vessels.go_to_goal(1, start=start), vessels.agent_go_to_goal(start=start)),
                           (vessels.braking(1, start=start), vessels.agent_braking(start=start)),
                           (vessels.track_prediction(1, start=start), vessels.agent_track_prediction(start=start))):
            # the per-vessel tracker is the joint one for one vessel: the same state [1, nk]
            np.testing.assert_allclose(np.asarray(per.init(x, jnp.int32(0), params)),
                                       np.asarray(joint.init(x, params)), atol=1e-6, strict=True)


def test_the_start_runs_under_jit_as_without():
    policy = vessels.go_to_goal(2)
    x = jnp.asarray([0, 0, 0, 1.4, 0, 0, 5, 5, 1.0, 0.8, 0.1, 0.1], jnp.float32)

    class P:
        goals = jnp.asarray([[20.0, 0.0], [5.0, 20.0]], jnp.float32)

    jitted = jax.jit(lambda x: policy.init(x, P))
    np.testing.assert_allclose(np.asarray(jitted(x)), np.asarray(policy.init(x, P)), atol=1e-6)


# ---------------------------------------------------------------------- the ancillary controllers
@pytest.mark.parametrize("start", hinf.STARTS)
def test_braking_policy_stops_every_vessel(start):
    # From the motion the tracker first holds the speed, so it stops later: from 1.8 m/s surge below
    # 0.05 m/s in 4.0 s (2.4 m) against 1.4 s (1.2 m) from rest (docs/vessels.md).
    x = jnp.asarray([0, 0, 0, 1.8, 0, 0, 5, 5, 1.0, 1.0, 0.2, 0.1], jnp.float32)
    speeds = np.abs(_closed_loop(vessels.braking(2, start=start), x, None, 60).reshape(2, 6)[:, 3:])
    assert speeds.max() < 0.25


def test_go_to_goal_reaches_the_goals():
    class P:
        goals = jnp.asarray([[8.0, 0.0], [0.0, 8.0]], jnp.float32)

    x = jnp.zeros(12, jnp.float32)  # both at the origin, heading +x
    pos = _closed_loop(vessels.go_to_goal(2), x, P, 200).reshape(2, 6)[:, :2]
    np.testing.assert_allclose(pos, np.asarray(P.goals), atol=0.5)


def test_constant_ancillaries_drive_every_vessel_alike():
    slow, fast = vessels.go_slow(3), vessels.go_fast(3)
    np.testing.assert_allclose(np.asarray(slow.sequence(None, None)), np.tile([1.5, 1.5, 0, 0], 3))
    np.testing.assert_allclose(np.asarray(fast.sequence(None, None)), np.tile([6.0, 6.0, 0, 0], 3))

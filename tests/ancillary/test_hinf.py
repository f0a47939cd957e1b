"""The H-infinity velocity tracker: synthesis facts, a stable discrete loop, step tracking on the
nonlinear model with saturated thrusts, and the vessel ancillary controllers built on it."""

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


def _track(tracker, reference, s0=np.zeros(6), steps=100):
    """Closed loop of one vessel (RK4 model, thrusts clipped to +-6 N) tracking a constant reference."""
    ref = jnp.asarray(reference, jnp.float32)

    def body(carry, _):
        s, xc = carry
        f, xc = hinf.tracker_update(tracker, xc, (ref - s[3:])[None])
        s = roboat.step(s, jnp.clip(f[0], -roboat.F_MAX, roboat.F_MAX))
        return (s, xc), s

    carry = (jnp.asarray(s0, jnp.float32), jnp.zeros((1, tracker.order), jnp.float32))
    return np.asarray(jax.lax.scan(body, carry, None, length=steps)[1])


def _closed_loop(policy, x, params, steps):
    """A joint closed loop under a stateful policy (thrusts clipped): the final joint state."""
    dyn = roboat.joint_dynamics(x.shape[0] // 6)

    def body(carry, t):
        x, ps = carry
        f, ps = policy.policy(x, t, params, ps)
        return (dyn(x, jnp.clip(f, -6.0, 6.0), None), ps), None

    return np.asarray(jax.lax.scan(body, (x, policy.init(x, params)), jnp.arange(steps))[0][0])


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


def test_braking_policy_stops_every_vessel():
    x = jnp.asarray([0, 0, 0, 1.8, 0, 0, 5, 5, 1.0, 1.0, 0.2, 0.1], jnp.float32)
    speeds = np.abs(_closed_loop(vessels.braking(2), x, None, 60).reshape(2, 6)[:, 3:])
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

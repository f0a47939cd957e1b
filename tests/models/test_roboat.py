"""The Roboat model: steady surge speed, pure yaw, the Coriolis term does no work, the joint model."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.models import roboat


def _simulate(s0, f, steps, p=roboat.NOMINAL, dt=roboat.DT):
    f = jnp.asarray(f, jnp.float32)

    def body(s, _):
        s = roboat.step(s, f, p, dt)
        return s, s

    return np.asarray(jax.lax.scan(body, jnp.asarray(s0, jnp.float32), None, length=steps)[1], np.float64)


@pytest.mark.parametrize("thrust", [1.5, 3.0, 6.0])
def test_equal_surge_thrusts_reach_the_steady_speed_b_f_over_d(thrust):
    xs = _simulate(np.zeros(6), [thrust, thrust, 0.0, 0.0], 300)  # 30 s = 15 surge time constants
    expected = 2.0 * thrust / roboat.NOMINAL.d11
    assert expected == roboat.steady_surge_speed(thrust)
    np.testing.assert_allclose(xs[-1, 3], expected, rtol=1e-4)
    np.testing.assert_allclose(xs[-1, [1, 2, 4, 5]], 0.0, atol=1e-6)  # straight along +x, no sway, no yaw
    assert roboat.steady_surge_speed(roboat.F_MAX) == pytest.approx(2.0)  # the top speed


def test_opposite_thrusts_give_a_pure_yaw():
    # Opposite surge thrusts: no net force, moment a f; steady r = a f / d33, the vessel turns on the spot.
    f = 2.0
    xs = _simulate(np.zeros(6), [f, -f, 0.0, 0.0], 200)
    p = roboat.NOMINAL
    np.testing.assert_allclose(xs[-1, 5], p.a * f / p.d33, rtol=1e-4)
    np.testing.assert_allclose(xs[:, [0, 1, 3, 4]], 0.0, atol=1e-5)
    # The same with the sway pair: moment b f.
    xs = _simulate(np.zeros(6), [0.0, 0.0, f, -f], 200)
    np.testing.assert_allclose(xs[-1, 5], p.b * f / p.d33, rtol=1e-4)
    np.testing.assert_allclose(xs[:, [0, 1, 3, 4]], 0.0, atol=1e-5)


def test_coriolis_term_does_no_work():
    rng = np.random.default_rng(0)
    for nu in rng.normal(size=(20, 3)):
        assert abs(float(jnp.dot(jnp.asarray(nu), roboat.coriolis_force(jnp.asarray(nu))))) < 1e-4
    # Undamped and unforced, the energy stays constant while the velocities exchange energy.
    undamped = roboat.NOMINAL._replace(d11=0.0, d22=0.0, d33=0.0)
    s0 = np.array([0.0, 0.0, 0.3, 1.0, 0.4, 0.8])
    xs = _simulate(s0, np.zeros(4), 400, undamped, dt=0.01)
    e0 = float(roboat.kinetic_energy(s0))
    energy = np.asarray(roboat.kinetic_energy(xs))
    np.testing.assert_allclose(energy, e0, rtol=1e-4)
    assert np.ptp(xs[:, 3]) > 0.1  # ... and C really acts: surge changes


def test_body_velocities_are_rotated_into_the_world_frame():
    # Moving at 1 m/s in surge with heading pi/2 goes along +y.
    d = roboat.derivative(jnp.asarray([0.0, 0.0, np.pi / 2, 1.0, 0.0, 0.0]), jnp.zeros(4))
    np.testing.assert_allclose(np.asarray(d[:3]), [0.0, 1.0, 0.0], atol=1e-6)
    d = roboat.derivative(jnp.asarray([0.0, 0.0, np.pi / 2, 0.0, 1.0, 0.0]), jnp.zeros(4))
    np.testing.assert_allclose(np.asarray(d[:3]), [-1.0, 0.0, 0.0], atol=1e-6)  # sway to port = -x


def test_joint_model_is_vessel_major_and_independent():
    f = roboat.joint_dynamics(3)
    rng = np.random.default_rng(1)
    x = rng.normal(size=18).astype(np.float32)
    u = rng.uniform(-6, 6, size=12).astype(np.float32)
    out = np.asarray(f(jnp.asarray(x), jnp.asarray(u), None))
    for a in range(3):
        one = np.asarray(roboat.step(jnp.asarray(x[6 * a:6 * a + 6]), jnp.asarray(u[4 * a:4 * a + 4])))
        np.testing.assert_allclose(out[6 * a:6 * a + 6], one, rtol=1e-6, atol=1e-6)
    lo, hi = roboat.joint_bounds(3)
    assert lo.shape == (12,) and np.all(hi == 6.0) and np.all(lo == -6.0)


def test_with_coriolis_straight_motion_is_unstable_above_the_critical_speed():
    u_star = roboat.critical_surge_speed()
    assert u_star == pytest.approx(np.sqrt(8 * 1.35 / (12 * 12)), rel=1e-12) and 0.27 < u_star < 0.28
    assert np.linalg.eigvals(roboat.sway_yaw_matrix(0.9 * u_star)).real.max() < 0
    assert np.linalg.eigvals(roboat.sway_yaw_matrix(1.5)).real.max() == pytest.approx(2.4, abs=0.05)
    # A tiny yaw-rate perturbation at 1.5 m/s under full-ahead thrust: spins out with C, not without.
    s0 = [0.0, 0.0, 0.0, 1.5, 0.0, 0.005]
    f = [4.5, 4.5, 0.0, 0.0]
    assert abs(_simulate(s0, f, 30)[-1, 2]) > 1.0
    assert abs(_simulate(s0, f, 30, roboat.WITHOUT_CORIOLIS)[-1, 2]) < 0.01

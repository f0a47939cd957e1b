"""The QUBE pendulum's ancillary controllers (LQR, LQI, energy swing-up) and the switching baseline."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.ancillary import qube as ctrl
from biased_mppi.models import qube
from biased_mppi.numerics import wrap_angle

BOTTOM = jnp.array([0.0, np.pi, 0.0, 0.0])


@functools.partial(jax.jit, static_argnums=(0, 2))
def _closed_loop(policy, x0, steps, params=None, offset=0.0):
    """Closed loop on the plant ``params`` (None: nominal), with a constant voltage ``offset`` added
    to the input. Returns (states x_1..x_steps [steps, 4], inputs [steps, 1], policy states [steps])."""

    def body(carry, t):
        x, pstate = carry
        if policy.stateful:
            u, pstate = policy.policy(x, t, params, pstate)
        else:
            u = policy.policy(x, t, params)
        x = qube.dynamics(x, u + offset, params)
        return (x, pstate), (x, u, pstate)

    pstate0 = policy.init(x0, params) if policy.stateful else jnp.zeros(())
    return jax.lax.scan(body, (x0, pstate0), jnp.arange(steps, dtype=jnp.int32))[1]


@functools.cache
def _policies():
    return {"lqr": ctrl.lqr(), "lqi": ctrl.lqi(), "ebc": ctrl.energy_swing_up(), "switching": ctrl.switching()}


def _alpha(states):
    return np.abs(np.asarray(wrap_angle(states[..., 1])))


def test_lqr_and_lqi_closed_loops_are_stable_on_the_linearisation():
    a, b = qube.linearize_top()
    k = ctrl.lqr_gain()
    assert np.abs(np.linalg.eigvals(a - b @ k)).max() < 0.95
    # Quanser's balance gain for comparison [-2, 35, -1.5, 3]: same signs, same order of magnitude.
    np.testing.assert_array_equal(np.sign(k[0]), [-1, 1, -1, 1])
    ki = ctrl.lqi_gain()  # augmented with z' = z + DT (theta - theta_ref)
    a_aug = np.block([[a, np.zeros((4, 1))], [np.array([[qube.DT, 0, 0, 0]]), np.ones((1, 1))]])
    b_aug = np.vstack([b, np.zeros((1, 1))])
    assert np.abs(np.linalg.eigvals(a_aug - b_aug @ ki)).max() < 0.999


def test_lqr_balances_and_brings_the_arm_to_theta_ref_from_an_offset():
    # From 0.15 rad off the top, moving at 0.5 rad/s, 0.3 rad from theta_ref: within 6 s every state
    # error is below 1e-3, and the pendulum never leaves |alpha| < 0.2 on the way.
    states, inputs, _ = _closed_loop(_policies()["lqr"], jnp.array([0.7, 0.15, 0.0, 0.5]), 300)
    np.testing.assert_allclose(states[-1], [1.0, 0.0, 0.0, 0.0], atol=1e-3)
    assert _alpha(states).max() < 0.2 and np.abs(inputs).max() <= qube.V_MAX


def test_lqi_tracks_theta_ref_and_rejects_a_constant_voltage_offset():
    lqi, lqr = _policies()["lqi"], _policies()["lqr"]
    # A 1-rad arm step from upright at rest: |theta - 1| < 0.02 from 4 s on, alpha within 0.15 rad.
    states, _, _ = _closed_loop(lqi, jnp.zeros(4), 300)
    assert np.abs(np.asarray(states[200:, 0]) - 1.0).max() < 0.02
    assert _alpha(states).max() < 0.15
    # A 0.3 V actuator offset leaves the LQR's arm off theta_ref; the LQI's integrator removes it.
    x0 = jnp.array([0.7, 0.15, 0.0, 0.5])
    lqr_states, _, _ = _closed_loop(lqr, x0, 300, None, 0.3)
    lqi_states, _, z = _closed_loop(lqi, x0, 300, None, 0.3)
    assert abs(float(lqr_states[-1, 0]) - 1.0) > 0.1
    assert abs(float(lqi_states[-1, 0]) - 1.0) < 5e-3 and _alpha(lqi_states[-1]) < 1e-3
    assert float(z[-1]) < 0.0  # the integrator holds the compensation for the positive offset


def test_energy_swing_up_pumps_from_the_bottom_and_reaches_the_top():
    policy = _policies()["ebc"]
    u0 = policy.policy(BOTTOM, 0, None)
    assert float(u0[0]) > 1.0  # the sign(0) tie at rest is broken: it pushes from alpha = pi
    states, inputs, _ = _closed_loop(policy, BOTTOM, 150)  # 3 s, alone
    energy = np.asarray(jax.vmap(qube.energy)(states)) / float(qube.upright_energy())
    assert energy[:50].max() > 0.9  # near E_r within 1 s (measured: 0.5 s)
    assert (_alpha(states) < 0.2).any()  # reaches the top region (measured: after 1.04 s)
    assert np.abs(inputs).max() <= qube.V_MAX
    # Above E_r it brakes: at the top moving fast, the input opposes the pumping direction.
    fast = jnp.array([0.0, 0.5, 0.0, 15.0])
    assert float(policy.policy(fast, 0, None)[0]) < 0.0


@pytest.mark.parametrize(
    "x, mode",
    [
        ([0.0, 0.01, 0.0, 0.05], ctrl.LQI),
        ([3.0, -0.04, 5.0, -0.09], ctrl.LQI),  # arm state does not matter
        ([0.0, 2 * np.pi + 0.01, 0.0, 0.0], ctrl.LQI),  # alpha is wrapped
        ([0.0, 0.01, 0.0, 0.5], ctrl.LQR),  # near the top but moving
        ([0.0, 0.1, 0.0, 0.0], ctrl.LQR),
        ([0.0, -0.19, 0.0, 3.0], ctrl.LQR),
        ([0.0, 0.3, 0.0, 0.0], ctrl.EBC),
        ([0.0, np.pi, 0.0, 0.0], ctrl.EBC),
        ([0.0, -2 * np.pi + 0.5, 0.0, 0.0], ctrl.EBC),
    ],
)
def test_switching_mode_regions(x, mode):
    assert int(ctrl.switching_mode(jnp.array(x))) == mode


def test_switching_uses_the_selected_controller():
    sw, lqr, ebc = _policies()["switching"], _policies()["lqr"], _policies()["ebc"]
    z0 = sw.init(BOTTOM, None)
    for x, expected in [([0.5, np.pi - 1.0, 2.0, 3.0], ebc), ([0.5, 0.1, 2.0, 3.0], lqr)]:
        x = jnp.array(x)
        u, z = sw.policy(x, 0, None, z0)
        np.testing.assert_allclose(u, expected.policy(x, 0, None), rtol=1e-6)
        assert float(z) == 0.0  # the integrator is frozen outside the LQI region
    x = jnp.array([0.5, 0.01, 0.0, 0.0])
    u, z = sw.policy(x, 0, None, z0)
    u_lqi, z_lqi = _policies()["lqi"].policy(x, 0, None, z0)
    np.testing.assert_allclose(u, u_lqi, rtol=1e-6)
    assert float(z) == pytest.approx(qube.DT * (0.5 - 1.0)) and float(z_lqi) == float(z)


def test_switching_swings_up_balances_and_tracks_from_the_bottom():
    # Nominal plant, 10 s from hanging at rest. Measured: upright (|alpha| < 0.1) for good from
    # 1.88 s, |theta - 1| < 0.05 for good from 4.4 s. Tolerances: upright during the whole last 7 s,
    # |theta - 1| < 0.01 during the last 4 s and at rest at the end.
    states, inputs, z = _closed_loop(_policies()["switching"], BOTTOM, 500)
    assert _alpha(states[150:]).max() < 0.1
    assert np.abs(np.asarray(states[300:, 0]) - 1.0).max() < 0.01
    np.testing.assert_allclose(states[-1, 2:], 0.0, atol=1e-2)
    assert np.abs(inputs).max() <= qube.V_MAX
    modes = np.asarray(jax.vmap(ctrl.switching_mode)(states))
    assert modes[0] == ctrl.EBC and modes[-1] == ctrl.LQI
    assert np.all(np.asarray(z)[: np.argmax(modes == ctrl.LQI)] == 0.0)  # no wind-up before the LQI


def test_switching_works_on_perturbed_plants_under_vmap():
    # The controllers keep the nominal design; 16 plants with every parameter perturbed by 5 % (std).
    # Measured: 200/200 such plants swing up. Tolerance: all 16 upright during the last 4 s of 8 s.
    params = jax.vmap(qube.perturbed)(jax.random.split(jax.random.key(7), 16))
    run = jax.vmap(lambda p: _closed_loop.__wrapped__(_policies()["switching"], BOTTOM, 400, p)[0])
    states = jax.jit(run)(params)
    assert _alpha(states[:, 200:]).max() < 0.1


@pytest.mark.parametrize("name", ["lqr", "lqi", "ebc", "switching"])
def test_policies_jit_vmap_bounds_and_ignore_runtime_params(name):
    policy = _policies()[name]
    states = jax.random.uniform(jax.random.key(0), (64, 4), minval=-1.0, maxval=1.0) * jnp.array([3.0, 4.0, 20.0, 30.0])
    states = states.at[:8, 1].multiply(0.01).at[:8, 3].multiply(0.001)  # a few near the top at rest
    if policy.stateful:
        pstates = jnp.linspace(-0.5, 0.5, 64)
        eager = [policy.policy(x, 0, None, z) for x, z in zip(states[:4], pstates[:4])]
        fn = jax.jit(jax.vmap(lambda x, z: policy.policy(x, 0, None, z)))
        inputs, nxt = fn(states, pstates)
        for i, (u, zn) in enumerate(eager):
            np.testing.assert_allclose(inputs[i], u, rtol=1e-5, atol=1e-5)
            np.testing.assert_allclose(nxt[i], zn, rtol=1e-5, atol=1e-7)
        plant = qube.perturbed(jax.random.key(1))
        np.testing.assert_array_equal(policy.policy(states[0], 0, plant, pstates[0])[0], eager[0][0])
        assert float(policy.init(states[0], None)) == 0.0
    else:
        eager = [policy.policy(x, 0, None) for x in states[:4]]
        fn = jax.jit(jax.vmap(lambda x: policy.policy(x, 0, None)))
        inputs = fn(states)
        for i, u in enumerate(eager):
            np.testing.assert_allclose(inputs[i], u, rtol=1e-5, atol=1e-5)
        np.testing.assert_array_equal(policy.policy(states[0], 0, qube.perturbed(jax.random.key(1))), eager[0])
    assert inputs.shape == (64, 1)
    assert np.abs(np.asarray(inputs)).max() <= qube.V_MAX
    assert np.abs(np.asarray(inputs)).max() == qube.V_MAX or name == "ebc"  # large states saturate
    assert fn._cache_size() == 1

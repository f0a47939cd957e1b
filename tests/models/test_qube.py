"""The QUBE-Servo 2 model: physics (energy, damping), linearisation, parameter perturbation, cost."""

import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from biased_mppi.models import qube


_dynamics = jax.jit(qube.dynamics)


@jax.jit
def _energy_rollout(x0, params):
    """Total energies [251] of x_0..x_250 (5 s) with V = 0."""

    def body(x, _):
        x = qube.dynamics(x, jnp.zeros(1), params)
        return x, qube.total_energy(x, params)

    energies = jax.lax.scan(body, x0, None, length=250)[1]
    return jnp.concatenate([qube.total_energy(x0, params)[None], energies])


def test_total_energy_is_conserved_without_damping_or_motor_torque():
    # Dr = Dp = 0, V = 0 and km = 0 (back-EMF brakes the arm): the Lagrangian system is conservative.
    # Tolerance: relative drift below 1e-3 over 5 s (float32, RK4 at 5 ms; measured <= 4e-4), from a
    # slow swing, a near-bottom oscillation and a fast spin of both links.
    params = qube.NOMINAL._replace(Dr=0.0, Dp=0.0, km=0.0)
    x0 = jnp.array([[0.0, 2.0, 3.0, -1.0], [0.0, np.pi - 0.3, 0.0, 0.0], [0.0, 0.1, 5.0, 10.0]])
    energies = jax.vmap(_energy_rollout, (0, None))(x0, params)  # [3, 251]
    drift = jnp.max(jnp.abs(energies - energies[:, :1]), axis=1) / energies[:, 0]
    assert float(jnp.max(drift)) < 1e-3, drift


def test_damping_and_back_emf_only_dissipate():
    # With the nominal damping and V = 0 the energy never increases (a wrong back-EMF sign would pump).
    energies = _energy_rollout(jnp.array([0.0, 2.0, 3.0, -1.0]), qube.NOMINAL)
    assert bool(jnp.all(jnp.diff(energies) <= 1e-8))
    assert float(energies[-1]) < 0.01 * float(energies[0])


def test_energy_levels():
    e_r = qube.NOMINAL.mp * qube.G * qube.NOMINAL.Lp
    assert float(qube.upright_energy()) == pytest.approx(e_r)
    assert float(qube.energy(jnp.array([0.3, np.pi, 0.0, 0.0]))) == pytest.approx(0.0, abs=1e-8)
    assert float(qube.energy(jnp.array([0.3, 0.0, 2.0, 0.0]))) == pytest.approx(e_r, rel=1e-6)
    assert float(qube.total_energy(jnp.array([0.3, 2 * np.pi, 0.0, 0.0]))) == pytest.approx(e_r, rel=1e-6)
    # Kinetic part of the swing-up energy: 1/2 (mp Lp^2 / 12) alpha_dot^2.
    jp = qube.NOMINAL.mp * qube.NOMINAL.Lp**2 / 12
    assert float(qube.energy(jnp.array([0.0, np.pi, 0.0, 3.0]))) == pytest.approx(0.5 * jp * 9.0, rel=1e-5)


def test_continuous_linearisation_matches_the_notes_and_finite_differences():
    a, b = qube.linearize_top_continuous()
    # Check values of the implementation notes (Sec. 2.2): within 1 % (they are rounded to 3-4 digits).
    np.testing.assert_allclose(a[2], [0.0, 149.3, -7.06, -0.49], rtol=0.01, atol=1e-6)
    np.testing.assert_allclose(a[3], [0.0, 261.6, -6.98, -0.86], rtol=0.01, atol=1e-6)
    np.testing.assert_allclose(b[:, 0], [0.0, 0.0, 49.7, 49.1], rtol=0.01, atol=1e-6)
    np.testing.assert_array_equal(a[:2], [[0, 0, 1, 0], [0, 0, 0, 1]])
    # Central differences of ``derivative`` (float32, step 1e-3): agree to 1e-3 relative.
    f = jax.jit(qube.derivative)
    h, x0, u0 = 1e-3, np.zeros(4, np.float32), np.zeros(1, np.float32)
    fd_a = np.stack([(f(x0 + h * e, u0) - f(x0 - h * e, u0)) / (2 * h) for e in np.eye(4, dtype=np.float32)], 1)
    fd_b = (f(x0, u0 + h) - f(x0, u0 - h)) / (2 * h)
    np.testing.assert_allclose(fd_a, a, rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(np.asarray(fd_b)[:, None], b, rtol=1e-3, atol=1e-3)


def test_discrete_linearisation_is_the_zero_order_hold_of_the_continuous_one():
    ac, bc = qube.linearize_top_continuous()
    ad, bd = qube.linearize_top()
    m = scipy.linalg.expm(np.block([[ac, bc], [np.zeros((1, 5))]]) * qube.DT)
    np.testing.assert_allclose(ad, m[:4, :4], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(bd, m[:4, 4:], rtol=1e-4, atol=1e-5)


def test_input_is_clipped_and_none_means_nominal():
    x = jnp.array([0.2, 2.5, -1.0, 4.0])
    np.testing.assert_array_equal(_dynamics(x, jnp.array([25.0])), _dynamics(x, jnp.array([qube.V_MAX])))
    np.testing.assert_allclose(_dynamics(x, jnp.array([1.0])), _dynamics(x, jnp.array([1.0]), qube.NOMINAL), rtol=1e-6)
    # Upright at rest is an equilibrium at every arm angle; hanging too.
    for rest in ([1.3, 0.0, 0.0, 0.0], [-0.4, np.pi, 0.0, 0.0]):
        np.testing.assert_allclose(_dynamics(jnp.array(rest), jnp.zeros(1)), rest, atol=1e-6)


def test_perturbed_parameters():
    key = jax.random.key(3)
    p1, p2 = qube.perturbed(key), qube.perturbed(key)
    assert all(float(a) == float(b) for a, b in zip(p1, p2))  # same key, same plant
    p3 = qube.perturbed(jax.random.key(4))
    assert all(float(a) != float(b) for a, b in zip(p1, p3))
    # Spread over 4000 keys, under jit(vmap): gamma = p / nominal - 1 has mean 0 and std 0.05 per
    # field (tolerances: 5 standard errors), and the fields are uncorrelated (|rho| < 0.1).
    batch = jax.jit(jax.vmap(qube.perturbed))(jax.random.split(jax.random.key(0), 4000))
    gamma = np.stack([np.asarray(f) / n - 1.0 for f, n in zip(batch, qube.NOMINAL)], 1)  # [4000, 9]
    assert gamma.shape == (4000, 9)
    np.testing.assert_allclose(gamma.mean(0), 0.0, atol=5 * 0.05 / np.sqrt(4000))
    np.testing.assert_allclose(gamma.std(0), 0.05, rtol=0.06)
    corr = np.corrcoef(gamma.T)
    assert np.abs(corr - np.eye(9)).max() < 0.1
    small = qube.perturbed(key, std=0.01)
    assert max(abs(float(f) / n - 1) for f, n in zip(small, qube.NOMINAL)) < 0.05


def test_dynamics_vmaps_over_plants_and_jit_matches():
    params = jax.vmap(qube.perturbed)(jax.random.split(jax.random.key(1), 5))
    x, u = jnp.array([0.1, 3.0, 0.5, -2.0]), jnp.array([3.0])
    batched = jax.jit(jax.vmap(qube.dynamics, (None, None, 0)))(x, u, params)
    for i in range(5):
        one = _dynamics(x, u, jax.tree_util.tree_map(lambda f: f[i], params))
        np.testing.assert_allclose(batched[i], one, rtol=1e-5, atol=1e-6)
    # Different plants give different next states (the perturbation reaches the equations).
    assert float(jnp.std(batched[:, 3])) > 1e-4


def test_running_cost_hand_values():
    assert float(qube.running_cost(jnp.array([1.0, 0.0, 0.0, 0.0]), jnp.zeros(1))) == 0.0
    # 100 ((0 - 1)^2 + 0.1^2) + 1 + 2 * 1, alpha wrapped from 2 pi + 0.1.
    x = jnp.array([0.0, 2 * np.pi + 0.1, 1.0, -1.0])
    assert float(qube.running_cost(x, jnp.array([5.0]))) == pytest.approx(104.0, rel=1e-5)
    assert float(qube.running_cost(jnp.array([0.0, np.pi, 0.0, 0.0]), None, theta_ref=0.0)) == pytest.approx(
        100 * np.pi**2, rel=1e-5)


def test_float64_model_and_swing_up_match_float32():
    # In a subprocess: 64-bit JAX is a process-wide switch.
    code = textwrap.dedent(
        """
        import jax
        jax.config.update("jax_enable_x64", True)
        import jax.numpy as jnp, numpy as np
        from biased_mppi.ancillary import qube as ctrl
        from biased_mppi.models import qube
        ebc = ctrl.energy_swing_up()
        out = {}
        for dtype in (jnp.float32, jnp.float64):
            x = jnp.array([0.2, 2.5, -0.5, 3.0], dtype)
            u = ebc.policy(x, 0, None)
            nxt = qube.dynamics(x, u, qube.perturbed(jax.random.key(0)))  # float64 parameters
            assert u.dtype == nxt.dtype == dtype, (u.dtype, nxt.dtype)
            out[dtype] = (np.asarray(u, np.float64), np.asarray(nxt, np.float64))
        np.testing.assert_allclose(out[jnp.float32][0], out[jnp.float64][0], rtol=1e-4)
        np.testing.assert_allclose(out[jnp.float32][1], out[jnp.float64][1], rtol=1e-4, atol=1e-6)
        print("ok")
        """
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("ok")

"""Samplers: the noise each one draws has the temporal covariance it declares, and a controller
built on any of them is deterministic and behaves the same eagerly, under jit, vmap and scan."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.core import Controller, EtaBand, FeedbackPolicy, MPPIConfig
from biased_mppi.core.filters import SavitzkyGolay
from biased_mppi.core.samplers import coloured, halton_spline, knots, sample_noise, white

DT = 0.1
SIGMA_S = np.array([[0.5, 0.2], [0.2, 0.3]])  # non-diagonal: the controller takes its Cholesky factor

# T = 13 puts the knots of knots(4) on steps 0, 4, 8, 12, so steps 2, 6, 10 lie halfway between two.
T_COV, M_COV, N_COV = 13, 2, 8000

GAUSSIAN = {
    "white-hash": white("hash"),
    "white-jax": white("jax"),
    "knots-linear": knots(4),
    "knots-linear-raw": knots(4, normalize=False),
    "knots-cubic": knots(4, kind="cubic"),
    "knots-cubic-raw": knots(4, kind="cubic", normalize=False),
    "knots-rbf": knots(4, kind="rbf"),
    "knots-rbf-raw": knots(4, kind="rbf", normalize=False),
    "coloured-0": coloured(0.0),
    "coloured-1": coloured(1.0),
    "coloured-2": coloured(2.0),
    "coloured-per-input": coloured([0.5, 2.0]),
}
HALTON = {"halton-reuse": halton_spline(reuse=True), "halton-fresh": halton_spline(reuse=False)}
ALL = {**GAUSSIAN, **HALTON}
RANDOM = {k: v for k, v in ALL.items() if k != "halton-reuse"}  # every sampler whose noise depends on the key


@functools.cache
def _jitted(sampler):
    return jax.jit(functools.partial(sample_noise, sampler), static_argnums=(1, 2, 3))


def draw(sampler, key=1, T=T_COV, m=M_COV, N=N_COV):
    """z [T, m, N] as float64 NumPy (jitted: one compilation instead of one per primitive)."""
    sampler.validate(T, m)
    return np.asarray(_jitted(sampler)(jax.random.key(key), T, m, N), np.float64)


def second_moments(z):
    """E[z_t,i z_s,i] per input [m, T, T] (the mean is known to be 0, so no centring)."""
    return np.einsum("tin,sin->its", z, z) / z.shape[-1]


# ------------------------------------------------------------------ 1. the declared covariance
@pytest.mark.parametrize("name", list(GAUSSIAN))
def test_gaussian_samplers_have_their_declared_temporal_covariance(name):
    sampler = GAUSSIAN[name]
    z = draw(sampler)
    C = sampler.temporal_covariance(T_COV, M_COV)
    # For Gaussian z the estimate E[z_t z_s] over N draws has standard deviation
    # sqrt((C_tt C_ss + C_ts^2) / N) (<= sqrt(2 / N) = 0.016 here). 5.5 sigma per entry: over the ~500
    # entries checked per sampler (~6000 in all) a false alarm has probability ~2e-4, and a 10% error
    # in a variance (0.1 > 5.5 x 0.016) still fails. Measured worst over the 12 samplers: 2.9 sigma
    # (covariance), 2.6 (mean), 4.8 (cross term, white-jax with key 1; 2.4-3.1 for keys 0, 2..11).
    d = np.diagonal(C, axis1=1, axis2=2)
    sd = np.sqrt((d[:, :, None] * d[:, None, :] + C**2) / N_COV)
    np.testing.assert_array_less(np.abs(second_moments(z) - C), 5.5 * sd + 1e-9)
    # Zero mean: standard deviation sqrt(C_tt / N) per step.
    np.testing.assert_array_less(np.abs(z.mean(-1)).T, 5.5 * np.sqrt(d / N_COV))
    # The inputs are independent of each other: E[z_t,0 z_s,1] = 0, standard deviation
    # sqrt(C0_tt C1_ss / N) per entry.
    cross = np.einsum("tn,sn->ts", z[:, 0], z[:, 1]) / N_COV
    np.testing.assert_array_less(np.abs(cross), 5.5 * np.sqrt(d[0][:, None] * d[1][None, :] / N_COV))


@pytest.mark.parametrize("name", list(HALTON))
def test_halton_per_step_variance_matches_its_estimated_covariance(name):
    sampler = HALTON[name]
    # temporal_covariance is itself an estimate (4096 points, key 0); compare a different point count
    # and key. Quasi-random points: the errors are at or below Monte Carlo's sqrt(2 / N) = 0.022 at
    # N = 4000 (measured: <= 0.0094 on the diagonal, <= 0.020 off it, both for reuse=False, whose two
    # keys are two random shifts), so 0.03 and 0.05.
    z = draw(sampler, key=5, N=4000)
    C = sampler.temporal_covariance(T_COV, M_COV)
    emp = second_moments(z)
    np.testing.assert_allclose(np.diagonal(emp, axis1=1, axis2=2), np.diagonal(C, axis1=1, axis2=2), atol=0.03)
    np.testing.assert_allclose(emp, C, atol=0.05)
    np.testing.assert_allclose(z.mean(-1), 0.0, atol=0.02)  # measured <= 0.0033
    cross = np.einsum("tn,sn->ts", z[:, 0], z[:, 1]) / z.shape[-1]
    np.testing.assert_allclose(cross, 0.0, atol=0.03)  # measured <= 0.017 (reuse=False), 0.004 (reuse)


@pytest.mark.parametrize("kind", ["linear", "cubic", "rbf"])
def test_normalized_knots_have_unit_variance_at_every_step(kind):
    sampler = knots(4, kind=kind)
    C = sampler.temporal_covariance(T_COV, M_COV)
    np.testing.assert_allclose(np.diagonal(C, axis1=1, axis2=2), 1.0, rtol=1e-12)  # by construction
    var = draw(sampler).var(-1)  # [T, m]; standard deviation sqrt(2 / N) = 0.016: 5 sigma = 0.08
    # (measured <= 0.028 from 1)
    np.testing.assert_allclose(var, 1.0, atol=0.08)


def test_raw_knots_dip_between_knots():
    # Plain linear interpolation halfway between two N(0, 1) knots: (k_a + k_b) / 2, variance 1/2.
    C = knots(4, normalize=False).temporal_covariance(T_COV, 1)[0]
    np.testing.assert_allclose(np.diag(C)[[0, 4, 8, 12]], 1.0, rtol=1e-12)
    np.testing.assert_allclose(np.diag(C)[[2, 6, 10]], 0.5, rtol=1e-12)
    np.testing.assert_allclose(np.diag(C)[[1, 3]], 0.75**2 + 0.25**2, rtol=1e-12)
    var = draw(knots(4, normalize=False)).var(-1)
    # standard deviation of a variance-v estimate: v sqrt(2 / N) = 0.008 at v = 1/2; 5 sigma = 0.04
    np.testing.assert_allclose(var[[2, 6, 10]], 0.5, atol=0.04)
    np.testing.assert_allclose(var[[0, 4, 8, 12]], 1.0, atol=0.08)
    # Catmull-Rom halfway between interior knots: weights (-1, 9, 9, -1) / 16, variance 164 / 256.
    C = knots(4, kind="cubic", normalize=False).temporal_covariance(T_COV, 1)[0]
    np.testing.assert_allclose(C[6, 6], 164 / 256, rtol=1e-12)
    # The raw interpolants pass through the knots and reproduce straight lines (rows sum to 1 and a
    # linear knot sequence gives the same line at every step).
    for kind in ("linear", "cubic"):
        s = knots(4, kind=kind, normalize=False)
        W, p = s.matrix(T_COV), s.positions(T_COV)
        np.testing.assert_allclose(W[p.astype(int)], np.eye(len(p)), atol=1e-12)
        np.testing.assert_allclose(W @ (0.3 - 0.2 * p), 0.3 - 0.2 * np.arange(T_COV), atol=1e-12)
    rbf = knots(4, kind="rbf", normalize=False)
    np.testing.assert_allclose(rbf.matrix(T_COV)[[0, 4, 8, 12]], np.eye(4), atol=1e-6)


def test_knot_counts_may_be_numpy_integers_but_not_bools():
    knots(np.int64(4)).validate(T_COV, 2)
    np.testing.assert_array_equal(knots(np.int64(4)).matrix(T_COV), knots(4).matrix(T_COV))
    knots(num_knots=np.int32(5), kind="rbf").validate(T_COV, 2)
    halton_spline(num_knots=np.int64(6)).validate(T_COV, 2)
    with pytest.raises(ValueError, match="spacing must be an integer"):
        knots(True).validate(T_COV, 2)
    with pytest.raises(ValueError, match="spacing must be an integer"):
        knots(4.0).validate(T_COV, 2)
    with pytest.raises(ValueError, match="spacing must be an integer in \\[1, T - 1\\] = \\[1, 12\\]"):
        knots(13).validate(T_COV, 2)


def test_coloured_noise_correlation_grows_with_beta():
    T = 20
    # beta = 0 is white: C = I, and the noise is the white sampler's for the same key.
    np.testing.assert_allclose(coloured(0.0).temporal_covariance(T, 2), np.eye(T)[None].repeat(2, 0), atol=1e-12)
    np.testing.assert_array_equal(draw(coloured(0.0), T=T, N=64), draw(white(), T=T, N=64))
    lag1 = []
    for beta in (0.5, 1.0, 2.0):
        C = coloured(beta).temporal_covariance(T, 1)[0]
        # Stationary (Toeplitz) with unit variance, positive semi-definite.
        np.testing.assert_allclose(np.diag(C), 1.0, rtol=1e-12)
        for lag in range(T):
            np.testing.assert_allclose(np.diagonal(C, lag), C[0, lag], rtol=1e-10, atol=1e-12)
        assert np.linalg.eigvalsh(C).min() > -1e-10
        # The empirical lag-1 correlation, averaged over the 19 pairs and 2 inputs (each with
        # standard deviation <= 1/sqrt(N) = 0.011): 0.03 is > 2.5 sigma of a single pair
        # (measured <= 0.004 off).
        z = draw(coloured(beta), T=T)
        emp = np.mean(z[1:] * z[:-1])
        np.testing.assert_allclose(emp, C[0, 1], atol=0.03)
        lag1.append(emp)
    # Design values at T = 20: 0.299, 0.596, 0.912 (pink is 0.596).
    assert 0.0 < lag1[0] < lag1[1] < lag1[2]


@pytest.mark.parametrize("beta, m", [(1.0, 1), ([0.5, 2.0], 2)])
def test_coloured_noise_is_the_symmetric_root_times_the_white_draw_of_the_same_key(beta, m):
    # z = C^(1/2) w, with w the white sampler's draw for the key: checked in float64 against float32 rounding
    T, N = 50, 1024
    sampler = coloured(beta)
    w = draw(white(), key=3, T=T, m=m, N=N)
    roots = []
    for c in sampler.temporal_covariance(T, m):  # the symmetric square root of each input's C
        vals, vecs = np.linalg.eigh(c)
        roots.append(vecs @ np.diag(np.sqrt(np.clip(vals, 0.0, None))) @ vecs.T)
    roots = np.stack(roots)
    np.testing.assert_allclose(draw(sampler, key=3, T=T, m=m, N=N), np.einsum("its,sin->tin", roots, w),
                               rtol=0, atol=1e-5)


def test_coloured_per_input_exponents_apply_to_their_own_input():
    C = coloured([0.5, 2.0]).temporal_covariance(T_COV, 2)
    np.testing.assert_allclose(C[0], coloured(0.5).temporal_covariance(T_COV, 1)[0], rtol=1e-12)
    np.testing.assert_allclose(C[1], coloured(2.0).temporal_covariance(T_COV, 1)[0], rtol=1e-12)
    z = draw(coloured([0.5, 2.0]))
    emp = second_moments(z)
    # Lag-1 design values 0.278 and 0.865 at T = 13 (measured 0.284, 0.859); single-entry standard
    # deviation <= 0.011.
    np.testing.assert_allclose(np.mean(np.diagonal(emp[0], 1)), C[0, 0, 1], atol=0.03)
    np.testing.assert_allclose(np.mean(np.diagonal(emp[1], 1)), C[1, 0, 1], atol=0.03)
    with pytest.raises(ValueError, match="one exponent per input"):
        coloured([0.5, 1.0, 2.0]).validate(T_COV, 2)
    with pytest.raises(ValueError, match=">= 0"):
        coloured(-1.0).validate(T_COV, 2)


def test_halton_reuse_ignores_the_key_and_fresh_depends_on_it():
    reuse, fresh = halton_spline(reuse=True), halton_spline(reuse=False)
    np.testing.assert_array_equal(draw(reuse, key=0, N=256), draw(reuse, key=1, N=256))
    a, b = draw(fresh, key=0, N=256), draw(fresh, key=1, N=256)
    np.testing.assert_array_equal(a, draw(fresh, key=0, N=256))
    assert np.mean(np.abs(a - b)) > 0.3  # two independent shifts: E|a - b| ~ 0.9 per entry


def test_halton_per_step_variance_at_the_authors_settings():
    # The authors' horizon (T = 50, the Jackal example), m = 2, their defaults (T // 2 knots, s = 0.5).
    # Quasi-random points: the mean per-step variance is stable to +-0.001 between N = 256 and 16384.
    T, m, N = 50, 2, 2048
    reuse = draw(halton_spline(reuse=True), T=T, m=m, N=N)
    fresh = draw(halton_spline(reuse=False), T=T, m=m, N=N)
    # reuse=True (the smoothing spline) measured 0.608 here; the notes report 0.63 on the authors'
    # code. 0.025 admits both and still tells it from plain linear interpolation (2/3) and from
    # normalised noise (1).
    np.testing.assert_allclose(reuse.var(-1).mean(), 0.608, atol=0.025)
    # reuse=False interpolates the knots linearly: (1 - a)^2 + a^2 averaged over the offset a is 2/3
    # (measured 0.674; the knots sit at non-integer steps, so the average is not exact).
    np.testing.assert_allclose(fresh.var(-1).mean(), 2 / 3, atol=0.02)
    # Neither is normalised: at most 1 (at the knots), about 1/2 at the lowest.
    for z in (reuse, fresh):
        assert 0.4 < z.var(-1).min() and z.var(-1).max() < 1.03


# ------------------------------------------------------------------ 2. determinism and tracing
@pytest.mark.parametrize("name", list(ALL))
def test_same_key_same_noise_and_jit_equals_eager(name):
    sampler = ALL[name]
    T, m, N = 10, 2, 50
    sampler.validate(T, m)
    a = np.asarray(sampler.sample(jax.random.key(3), T, m, N))
    np.testing.assert_array_equal(a, np.asarray(sampler.sample(jax.random.key(3), T, m, N)))
    if name in RANDOM:
        assert np.mean(np.abs(a - np.asarray(sampler.sample(jax.random.key(4), T, m, N)))) > 0.2
    jitted = np.asarray(jax.jit(sampler.sample, static_argnums=(1, 2, 3))(jax.random.key(3), T, m, N))
    np.testing.assert_allclose(jitted, a, rtol=1e-6, atol=1e-6)  # float32 rounding of fused ops at most
    assert np.all(np.isfinite(a))


def point_dynamics(x, u, params=None):
    """A point in the plane driven by its velocity: x [2], u [2]."""
    return x + DT * u


def point_cost(x, u, t, params=None):
    goal = jnp.array([1.0, -0.5]) if params is None else params
    return jnp.sum((x - goal) ** 2) + 0.01 * jnp.sum(u**2)


def toward_goal(x, t, params):
    return 2.0 * (jnp.array([1.0, -0.5]) - x)


def point_controller(sampler, cost=point_cost, plan_filter=None, **kw):
    cfg = MPPIConfig(horizon=10, num_samples=32, state_dim=2, control_dim=2, noise_cov=SIGMA_S, lower=-1.0,
                     upper=1.0, temperature_rule=EtaBand(2, 5), sampler=sampler, plan_filter=plan_filter, **kw)
    return Controller(cfg, point_dynamics, cost, ancillary=(FeedbackPolicy(toward_goal, "p"),))


# One per code path of the samplers (the default white "hash" runs in every test of test_controller.py;
# knots kinds share the banded gather path, except rbf, whose dense W takes the matmul path).
CONTROLLER_SAMPLERS = {
    "white-jax": (white("jax"), None),
    "knots-cubic": (knots(3, kind="cubic"), None),
    "knots-rbf": (knots(num_knots=5, kind="rbf"), None),
    "coloured-per-input": (coloured([1.0, 2.0]), None),
    "halton-reuse+sg": (halton_spline(reuse=True), SavitzkyGolay(5, 2)),  # the authors' preset
    "halton-fresh": (halton_spline(reuse=False), None),
}


@pytest.mark.parametrize("name", list(CONTROLLER_SAMPLERS))
def test_controller_with_each_sampler_is_the_same_eager_jit_vmap_and_scan(name):
    sampler, plan_filter = CONTROLLER_SAMPLERS[name]
    traces = []

    def counting_cost(x, u, t, params):
        traces.append(1)  # runs only while JAX traces the step
        return point_cost(x, u, t, params)

    ctrl = point_controller(sampler, counting_cost, plan_filter)
    x0 = jnp.array([0.0, 0.0])
    goal = jnp.array([1.0, -0.5])
    state0 = ctrl.init(jax.random.key(0))

    # No recompilation: later eager calls with another state, key and params value reuse the first.
    u1, s1, _ = ctrl.step(state0, x0, goal)
    traced = len(traces)
    assert traced > 0
    ctrl.step(s1, np.array([0.2, 0.1]), jnp.array([1.0, 0.0]))
    ctrl.step(ctrl.init(jax.random.key(9)), x0, jnp.array([0.5, 0.5]))
    assert len(traces) == traced

    # Same key, same result; another key, other samples and costs, except for the Halton set with
    # reuse=True, which ignores the key (the feedback and plan samples do not depend on it either).
    u_again, _, i_again = ctrl.step(ctrl.init(jax.random.key(0)), x0, goal)
    np.testing.assert_array_equal(u_again, u1)
    _, _, i_other = ctrl.step(ctrl.init(jax.random.key(1)), x0, goal)
    if name != "halton-reuse+sg":
        assert not np.allclose(i_other.costs, i_again.costs)
    else:
        np.testing.assert_array_equal(i_other.costs, i_again.costs)

    # Traced: one jitted, vmapped lax.scan episode per key equals a Python loop of eager steps from the
    # same key (the eager call is the packed fast path with NumPy out; traced, step returns JAX arrays
    # from the un-packed step). Both compile: that the sampler's noise is the same without any jit is
    # checked above, and the controller's own code under jax.disable_jit in test_controller.py.
    steps = 6
    keys = jax.random.split(jax.random.key(2), 3)
    xs0 = jnp.array([[0.0, 0.0], [0.5, 0.1], [-0.4, 0.3]])

    def episode(state, x):
        def body(carry, _):
            cs, x = carry
            u, cs, info = ctrl.step(cs, x, goal)
            return (cs, point_dynamics(x, u)), (u, info.costs, info.weights, cs.plan, cs.temperature)

        return jax.lax.scan(body, (state, x), None, length=steps)[1]

    out = jax.jit(jax.vmap(episode))(jax.vmap(ctrl.init)(keys), xs0)
    for i in range(3):
        state, x = ctrl.init(keys[i]), np.asarray(xs0[i])
        for k in range(steps):
            u, state, info = ctrl.step(state, x, goal)
            # float32: the compilations fuse and order sums differently; 1e-4 relative is ~1000 ulps,
            # and 6 closed-loop steps do not amplify it much (measured <= 6e-6 apart on costs ~10,
            # <= 3e-6 on the weights).
            for got, want in zip((out[0][i, k], out[1][i, k], out[3][i, k], out[4][i, k]),
                                 (u, info.costs, state.plan, state.temperature)):
                np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)
            np.testing.assert_allclose(out[2][i, k], info.weights, rtol=1e-3, atol=1e-6)
            x = np.asarray(point_dynamics(x, u))


# ------------------------------------------------------------------ 3. through the controller
# The controller maps z to L z whatever the sampler; one of each covariance shape: white, a per-step
# variance that varies along the horizon (raw knots), a different C per input, quasi-random (Halton).
@pytest.mark.parametrize("name", ["white-hash", "knots-linear-raw", "coloured-per-input", "halton-fresh"])
def test_controller_perturbations_have_covariance_C_tt_times_sigma_s(name):
    sampler = ALL[name]
    T, m, K = T_COV, 2, 4001  # sample 0 is the plan, samples 1..4000 the Gaussian-type ones
    cfg = MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=2, noise_cov=SIGMA_S,
                     record_samples=True, sampler=sampler)  # unbounded: nothing is clipped
    ctrl = Controller(cfg, point_dynamics, point_cost)
    plan = np.stack([np.linspace(-0.5, 0.5, T), np.linspace(0.3, -0.2, T)], axis=1)
    _, _, info = ctrl.step(ctrl.init(jax.random.key(6), plan=plan), jnp.zeros(2))
    V = np.asarray(info.sampled_controls, np.float64)
    np.testing.assert_allclose(V[0], plan, atol=1e-6)
    eps = V[1:] - plan[None]  # [N, T, m]
    N = eps.shape[0]
    C = sampler.temporal_covariance(T, m)  # [m, T, T]; the same C for both inputs here except per-input
    L = np.linalg.cholesky(SIGMA_S)
    # Cov(eps_t, eps_s)[a, b] = sum_i L[a, i] C_i[t, s] L[b, i]  (= C[t, s] Sigma_s when C_i is shared).
    design = np.einsum("ai,its,bi->tasb", L, C, L)
    emp = np.einsum("nta,nsb->tasb", eps, eps) / N
    diag = np.einsum("tata->ta", design)
    sd = np.sqrt((diag[:, :, None, None] * diag[None, None] + design**2) / N)
    # Per step: C[t, t] Sigma_s. 5 sigma of the Gaussian estimate (sd <= 0.011 here), the same reasoning
    # as above; measured worst 2.3 sigma per step, 3.1 across steps (Halton: 0.9 and 1.3).
    idx = np.arange(T)
    np.testing.assert_array_less(np.abs(emp[idx, :, idx] - design[idx, :, idx]), 5 * sd[idx, :, idx] + 1e-9)
    if np.allclose(C[0], C[1], rtol=0, atol=0):  # a shared C (not per-input betas, not Halton's estimate)
        np.testing.assert_allclose(design[idx, :, idx], np.diagonal(C[0])[:, None, None] * SIGMA_S, rtol=1e-12)
    # And across steps (the whole lag structure, both inputs).
    np.testing.assert_array_less(np.abs(emp - design), 5 * sd + 1e-9)


# ------------------------------------------------------------------ 5. classic weighting, coloured noise
@pytest.mark.parametrize("beta, natural_cov, bounded", [
    (1.0, None, False),  # Sigma = Sigma_s, one C for both inputs
    ([0.5, 2.0], None, True),  # a C per input (Cov is no Kronecker product); eps after clipping
    ([0.5, 2.0], [[0.4, -0.1], [-0.1, 0.6]], False),  # Sigma != Sigma_s
])
def test_classic_control_cost_with_coloured_noise_is_the_joint_gaussian_formula(beta, natural_cov, bounded):
    T, m, K, lam = 8, 2, 40, 0.5
    sampler = coloured(beta)
    bounds = {"lower": -0.8, "upper": 0.8} if bounded else {}
    cfg = MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=m, noise_cov=SIGMA_S, natural_cov=natural_cov,
                     temperature=lam, weighting="classic", sampler=sampler, record_samples=True, **bounds)
    ctrl = Controller(cfg, point_dynamics, point_cost, ancillary=(FeedbackPolicy(toward_goal, "p"),))
    U = np.stack([np.linspace(-0.4, 0.6, T), np.linspace(0.2, -0.1, T)], axis=1)  # inside the bounds
    _, _, info = ctrl.step(ctrl.init(jax.random.key(2), plan=U), np.array([0.1, -0.2]))
    V = np.asarray(info.sampled_controls, np.float64)  # [K, T, m], clipped
    if bounded:
        assert np.any(np.abs(V) >= 0.8 - 1e-7)  # some samples were clipped
    eps = (V - U[None]).reshape(K, T * m)  # index t * m + a
    Vf = V.reshape(K, T * m)
    sigma = SIGMA_S if natural_cov is None else np.asarray(natural_cov)
    L = np.linalg.cholesky(SIGMA_S)
    C = sampler.temporal_covariance(T, m)
    # Cov[(t, a), (s, b)] = sum_i L[a, i] C_i[t, s] L[b, i], the joint covariance of eps.
    cov = np.einsum("ai,its,bi->tasb", L, C, L).reshape(T * m, T * m)
    big = np.kron(np.eye(T), np.linalg.inv(sigma))
    quad_v = np.einsum("ki,ij,kj->k", Vf, big, Vf)  # V' (I_T kron Sigma^-1) V
    quad_eps = np.einsum("ki,ij,kj->k", eps, np.linalg.inv(cov), eps)  # eps' Cov^-1 eps
    expected = lam / 2 * (quad_v - quad_eps)
    # float32 inside the step (precisions cast from float64): the two quadratic forms (~1-10 here) partly
    # cancel, so the error is relative to the forms, not to their difference (which gets as small as 0.02):
    # measured <= 3e-7 of (lambda / 2) V' Sigma^-1 V + 1; tolerance 1e-5 of it.
    scale = lam / 2 * quad_v + 1.0
    np.testing.assert_array_less(np.abs(info.control_costs - expected), 1e-5 * scale)
    # The plan sample (index J = 1) has eps = 0: (lambda / 2) U' Sigma^-1 U only.
    np.testing.assert_allclose(info.control_costs[1], lam / 2 * np.sum(U @ np.linalg.inv(sigma) * U), rtol=1e-5)
    # The weights use S + control cost.
    total = np.asarray(info.costs, np.float64) + expected
    w = np.exp(-(total - total.min()) / lam)
    np.testing.assert_allclose(info.weights, w / w.sum(), rtol=2e-3, atol=1e-6)


@pytest.mark.parametrize("sampler", [knots(3), knots(3, kind="rbf"), halton_spline(), halton_spline(reuse=False)])
def test_classic_weighting_refuses_samplers_without_a_density(sampler):
    with pytest.raises(ValueError, match="weighting='biased'"):
        MPPIConfig(horizon=10, num_samples=16, state_dim=2, control_dim=2, weighting="classic", sampler=sampler)
    MPPIConfig(horizon=10, num_samples=16, state_dim=2, control_dim=2, sampler=sampler)  # biased accepts it

"""Samplers: the noise each one draws has the temporal covariance it declares, and a controller
built on any of them is deterministic and behaves the same eagerly, under jit, vmap and scan."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi import run_episode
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


def draw(sampler, key=1, T=T_COV, m=M_COV, N=N_COV):
    sampler.validate(T, m)
    return np.asarray(sample_noise(sampler, jax.random.key(key), T, m, N), np.float64)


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
    # sqrt((C_tt C_ss + C_ts^2) / N) (<= sqrt(2 / N) = 0.016 here). 5 sigma per entry: over the
    # 2 x 13 x 13 entries the chance of a false alarm is ~1e-4 (measured worst: 3.2 sigma).
    d = np.diagonal(C, axis1=1, axis2=2)
    sd = np.sqrt((d[:, :, None] * d[:, None, :] + C**2) / N_COV)
    np.testing.assert_array_less(np.abs(second_moments(z) - C), 5 * sd + 1e-9)
    # Zero mean: standard deviation sqrt(C_tt / N) per step.
    np.testing.assert_array_less(np.abs(z.mean(-1)).T, 5 * np.sqrt(d / N_COV))
    # The inputs are independent of each other: E[z_t,0 z_s,1] = 0, standard deviation
    # sqrt(C0_tt C1_ss / N) per entry.
    cross = np.einsum("tn,sn->ts", z[:, 0], z[:, 1]) / N_COV
    np.testing.assert_array_less(np.abs(cross), 5 * np.sqrt(d[0][:, None] * d[1][None, :] / N_COV))


@pytest.mark.parametrize("name", list(HALTON))
def test_halton_per_step_variance_matches_its_estimated_covariance(name):
    sampler = HALTON[name]
    # temporal_covariance is itself an estimate (4096 points, key 0); compare a different point count
    # and key. Quasi-random points: the errors are far below Monte Carlo's sqrt(2 / N) = 0.022 at
    # N = 4000 (measured: <= 0.006 on the diagonal, <= 0.02 off it), so 0.03 and 0.05.
    z = draw(sampler, key=5, N=4000)
    C = sampler.temporal_covariance(T_COV, M_COV)
    emp = second_moments(z)
    np.testing.assert_allclose(np.diagonal(emp, axis1=1, axis2=2), np.diagonal(C, axis1=1, axis2=2), atol=0.03)
    np.testing.assert_allclose(emp, C, atol=0.05)
    np.testing.assert_allclose(z.mean(-1), 0.0, atol=0.02)  # measured <= 0.002
    cross = np.einsum("tn,sn->ts", z[:, 0], z[:, 1]) / z.shape[-1]
    np.testing.assert_allclose(cross, 0.0, atol=0.03)  # measured <= 0.007


@pytest.mark.parametrize("kind", ["linear", "cubic", "rbf"])
def test_normalized_knots_have_unit_variance_at_every_step(kind):
    sampler = knots(4, kind=kind)
    C = sampler.temporal_covariance(T_COV, M_COV)
    np.testing.assert_allclose(np.diagonal(C, axis1=1, axis2=2), 1.0, rtol=1e-12)  # by construction
    var = draw(sampler).var(-1)  # [T, m]; standard deviation sqrt(2 / N) = 0.016: 5 sigma = 0.08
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
        # standard deviation <= 1/sqrt(N) = 0.011): 0.03 is > 2.5 sigma of a single pair.
        z = draw(coloured(beta), T=T)
        emp = np.mean(z[1:] * z[:-1])
        np.testing.assert_allclose(emp, C[0, 1], atol=0.03)
        lag1.append(emp)
    # Design values at T = 20: 0.299, 0.596, 0.912 (pink is 0.596).
    assert 0.0 < lag1[0] < lag1[1] < lag1[2]


def test_coloured_per_input_exponents_apply_to_their_own_input():
    C = coloured([0.5, 2.0]).temporal_covariance(T_COV, 2)
    np.testing.assert_allclose(C[0], coloured(0.5).temporal_covariance(T_COV, 1)[0], rtol=1e-12)
    np.testing.assert_allclose(C[1], coloured(2.0).temporal_covariance(T_COV, 1)[0], rtol=1e-12)
    z = draw(coloured([0.5, 2.0]))
    emp = second_moments(z)
    # Lag-1 design values 0.26 and 0.83 at T = 13; single-entry standard deviation <= 0.011.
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


CONTROLLER_SAMPLERS = {
    "white-hash": (white("hash"), None),
    "white-jax": (white("jax"), None),
    "knots-linear": (knots(3), None),
    "knots-cubic": (knots(3, kind="cubic"), None),
    "knots-rbf": (knots(num_knots=4, kind="rbf"), None),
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
    state0 = ctrl.init(jax.random.key(0))

    # No recompilation: a second eager call with another state, key and params reuses the first.
    u1, s1, _ = ctrl.step(state0, x0)
    traced = len(traces)
    ctrl.step(s1, np.array([0.2, 0.1]), jnp.array([1.0, 0.0]))
    ctrl.step(ctrl.init(jax.random.key(9)), x0, jnp.array([0.5, 0.5]))
    assert len(traces) == traced

    # Same key, same result; another key, another result (except the key-free Halton set, whose
    # samples are the same, but the feedback and plan samples make the step deterministic anyway).
    u_again, _, i_again = ctrl.step(ctrl.init(jax.random.key(0)), x0)
    np.testing.assert_array_equal(u_again, u1)
    _, _, i_other = ctrl.step(ctrl.init(jax.random.key(1)), x0)
    if name != "halton-reuse+sg":
        assert not np.allclose(i_other.costs, i_again.costs)
    else:
        np.testing.assert_array_equal(i_other.costs, i_again.costs)

    # jit (the eager fast path is a jitted step) equals the un-jitted step function.
    _, _, info1 = ctrl.step(state0, x0, jnp.array([1.0, -0.5]))
    with jax.disable_jit():
        u_e, s_e, info_e = ctrl._step(state0, x0, jnp.array([1.0, -0.5]))
    # float32: XLA fuses and reorders the sums; 1e-4 relative is ~1000 ulps.
    np.testing.assert_allclose(u1, u_e, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(info1.costs, info_e.costs, rtol=1e-4)
    np.testing.assert_allclose(s1.plan, s_e.plan, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(s1.temperature, s_e.temperature, rtol=1e-5)

    # vmap over keys (and states) equals a loop of single steps.
    keys = jax.random.split(jax.random.key(2), 3)
    xs = jnp.array([[0.0, 0.0], [0.5, 0.1], [-0.4, 0.3]])
    u_v, s_v, i_v = jax.jit(jax.vmap(ctrl.step))(jax.vmap(ctrl.init)(keys), xs)
    for i in range(3):
        u, s, info = ctrl.step(ctrl.init(keys[i]), xs[i])
        np.testing.assert_allclose(u_v[i], u, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(i_v.weights[i], info.weights, rtol=1e-4, atol=1e-7)
        np.testing.assert_allclose(s_v.plan[i], s.plan, rtol=1e-5, atol=1e-6)

    # A lax.scan episode equals a Python loop of eager steps.
    steps = 8
    ep = jax.jit(lambda s: run_episode(ctrl, s, x0, steps))(state0)
    state, x = state0, x0
    for k in range(steps):
        u, state, _ = ctrl.step(state, x)
        np.testing.assert_allclose(ep.controls[k], u, rtol=1e-4, atol=1e-5)
        x = point_dynamics(x, u)
    np.testing.assert_allclose(ep.states[-1], x, rtol=1e-4, atol=1e-5)


# ------------------------------------------------------------------ 3. through the controller
@pytest.mark.parametrize("name", ["white-hash", "white-jax", "knots-linear-raw", "knots-cubic", "knots-rbf",
                                  "coloured-2", "coloured-per-input", "halton-reuse", "halton-fresh"])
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
    # Per step: C[t, t] Sigma_s. 5 sigma of the Gaussian estimate (<= 0.011 here; Halton's quasi-random
    # errors are smaller still, measured worst 2.5 sigma-equivalents).
    idx = np.arange(T)
    np.testing.assert_array_less(np.abs(emp[idx, :, idx] - design[idx, :, idx]), 5 * sd[idx, :, idx] + 1e-9)
    if name != "coloured-per-input":
        np.testing.assert_allclose(design[idx, :, idx], np.diagonal(C[0])[:, None, None] * SIGMA_S, rtol=1e-12)
    # And across steps (the whole lag structure, both inputs).
    np.testing.assert_array_less(np.abs(emp - design), 5 * sd + 1e-9)

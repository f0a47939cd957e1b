"""The Savitzky-Golay plan filter: scipy's filter exactly, applied to the weighted average and clipped."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.signal import savgol_filter

from biased_mppi.core import Controller, MPPIConfig, OpenLoop
from biased_mppi.core.filters import SavitzkyGolay

DT = 0.1


@pytest.mark.parametrize("T, window, order", [(10, 9, 2), (20, 9, 2), (15, 5, 3), (9, 9, 0), (30, 7, 6),
                                              (12, 3, 1), (50, 21, 4)])
def test_savgol_equals_scipy_interp_mode(T, window, order):
    rng = np.random.default_rng(T * 100 + window * 10 + order)
    plan = rng.normal(size=(T, 3)).astype(np.float32)
    got = np.asarray(SavitzkyGolay(window, order).apply(jnp.asarray(plan)))
    want = savgol_filter(plan.astype(np.float64), window, order, axis=0, mode="interp")
    # float32 matmul: a sum of T terms (|F| entries <= 1, |plan| ~ 1), each rounded to ~6e-8
    # relative: measured <= 2e-7 apart over these cases; 1e-5 leaves a wide margin.
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    # Under jit too (the controller applies it inside its jitted step).
    np.testing.assert_allclose(np.asarray(jax.jit(SavitzkyGolay(window, order).apply)(plan)), got, rtol=1e-6,
                               atol=1e-6)


@pytest.mark.parametrize("window, order", [(9, 2), (5, 3), (7, 0)])
def test_savgol_keeps_polynomials_up_to_its_order(window, order):
    # A least-squares polynomial fit of degree p reproduces any polynomial of degree <= p, in the
    # interior and (mode="interp": the fit over the first / last window) at the ends.
    T = 16
    t = np.linspace(-1.0, 1.0, T)
    poly = np.stack([t**d for d in range(order + 1)], axis=1)  # [T, p + 1]
    F = SavitzkyGolay(window, order).matrix(T)
    np.testing.assert_allclose(F @ poly, poly, atol=1e-10)
    # And it smooths: white noise loses variance (a fit over w points keeps roughly (p + 1) / w of it).
    noise = np.random.default_rng(0).normal(size=(T, 2000))
    assert (F @ noise)[window // 2: T - window // 2].var() < 0.8 * noise.var()


def dynamics(x, u, params=None):
    """Double integrator: x = [position, velocity], u = [acceleration]."""
    return jnp.stack([x[0] + DT * x[1], x[1] + DT * u[0]])


def test_controller_plan_is_the_clipped_filtered_weighted_average():
    T = 16
    target = np.where(np.arange(T) < T // 2, 1.0, -1.0)[:, None]  # a step from the upper to the lower bound

    def cost(x, u, t, params):
        return 10.0 * (u[0] - jnp.asarray(target[:, 0])[t]) ** 2

    cfg = MPPIConfig(horizon=T, num_samples=48, state_dim=2, control_dim=1, noise_cov=0.3, lower=-1.0,
                     upper=1.0, temperature=0.5, plan_filter=SavitzkyGolay(9, 2), record_samples=True)
    ctrl = Controller(cfg, dynamics, cost, ancillary=(OpenLoop(lambda x0, p: jnp.asarray(target), "step"),))
    state = ctrl.init(jax.random.key(0))
    x = np.array([0.0, 0.0])
    clipped_somewhere = False
    for _ in range(3):
        u, next_state, info = ctrl.step(state, x)
        V = np.asarray(info.sampled_controls, np.float64)  # [K, T, 1], clipped
        w = np.asarray(info.weights, np.float64)
        average = np.einsum("k,ktm->tm", w, V)
        filtered = savgol_filter(average, 9, 2, axis=0, mode="interp")
        # The filter overshoots the step (a quadratic fit across it), beyond the bounds: the clip matters.
        clipped_somewhere |= bool(np.any(np.abs(filtered) > 1.0 + 1e-3))
        # float32 weights and a float32 average of 48 samples: measured <= 2e-8 apart.
        np.testing.assert_allclose(info.plan, np.clip(filtered, -1.0, 1.0), rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(u, info.plan[0])
        np.testing.assert_allclose(next_state.plan[:-1], info.plan[1:])
        assert not bool(info.fallback)
        state, x = next_state, np.asarray(dynamics(x, u))
    assert clipped_somewhere


@pytest.mark.parametrize(
    "plan_filter, match",
    [
        (SavitzkyGolay(8, 2), "odd integer"),
        (SavitzkyGolay(1, 0), "odd integer >= 3"),
        (SavitzkyGolay(9.0, 2), "odd integer"),
        (SavitzkyGolay(9, 9), "order must be an integer in \\[0, window - 1\\]"),
        (SavitzkyGolay(9, -1), "order"),
        (SavitzkyGolay(5, 2.0), "order"),
        (SavitzkyGolay(5, True), "order"),  # a bool is no order
        (SavitzkyGolay(11, 2), "longer than the horizon T = 10"),
        (object(), r"plan_filter .* lacks the PlanFilter method\(s\) \['validate', 'apply'\]: it needs validate\(horizon\)"),
    ],
)
def test_bad_filter_raises_when_the_config_is_built(plan_filter, match):
    with pytest.raises(ValueError, match=match):
        MPPIConfig(horizon=10, num_samples=16, state_dim=2, control_dim=1, plan_filter=plan_filter)


def test_window_equal_to_the_horizon_is_allowed():
    cfg = MPPIConfig(horizon=9, num_samples=16, state_dim=2, control_dim=1, plan_filter=SavitzkyGolay(9, 2))
    plan = np.random.default_rng(1).normal(size=(9, 1)).astype(np.float32)
    np.testing.assert_allclose(cfg.plan_filter.apply(jnp.asarray(plan)),
                               savgol_filter(plan, 9, 2, axis=0, mode="interp"), rtol=1e-5, atol=1e-5)


def test_numpy_integers_are_accepted_like_ints():
    # Windows read from arrays or config files are often NumPy integers (MPPIConfig accepts them for T).
    sg = SavitzkyGolay(np.int64(9), np.int32(2))
    cfg = MPPIConfig(horizon=np.int64(12), num_samples=16, state_dim=2, control_dim=1, plan_filter=sg)
    np.testing.assert_array_equal(cfg.plan_filter.matrix(12), SavitzkyGolay(9, 2).matrix(12))

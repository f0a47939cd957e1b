"""Never NaN: non-finite ancillary inputs, costs and rollouts are excluded, the step falls back to the
shifted plan exactly when nothing valid is left, eagerly and inside one jitted lax.scan; and the
trace-time checks of ancillary policies and temperature settings."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.core import Controller, EtaBand, FeedbackPolicy, FixedTemperature, MPPIConfig, OpenLoop

DT = 0.1
T, K, STEPS = 10, 24, 12
X0 = np.array([0.0, 0.0], np.float32)


def dynamics(x, u, params=None):
    """Double integrator: x = [position, velocity], u = [acceleration]."""
    return jnp.stack([x[0] + DT * x[1], x[1] + DT * u[0]])


def cost(x, u, t, params=None):
    return (x[0] - 1.0) ** 2 + 0.1 * x[1] ** 2 + 0.01 * u[0] ** 2


def pd(x, t, params):
    return jnp.array([2.0 * (1.0 - x[0]) - 1.5 * x[1]])


def make(ancillary=(), cost=cost, dynamics=dynamics, bounded=True, **kw):
    bounds = {"lower": -1.0, "upper": 1.0} if bounded else {}
    cfg = MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, noise_cov=0.5, record_samples=True,
                     temperature_rule=EtaBand(2, 5), **bounds, **kw)
    return Controller(cfg, dynamics, cost, ancillary=ancillary)


def run_eager(ctrl, state, flags):
    """STEPS closed-loop eager steps on the clean double integrator; params = the step's flag."""
    x, rows = X0, []
    for flag in flags:
        u, state, info = ctrl.step(state, x, np.float32(flag))
        rows.append({"u": np.asarray(u), "plan": np.asarray(state.plan), "temperature": np.asarray(state.temperature),
                     "fallback": bool(info.fallback), "costs": info.costs, "weights": info.weights,
                     "new_plan": info.plan, "sampled": info.sampled_controls})
        x = np.asarray(dynamics(x, u))
    return {k: np.stack([r[k] for r in rows]) for k in rows[0]}


def run_scan(ctrl, state, flags):
    """The same closed loop as one jitted lax.scan."""

    def body(carry, flag):
        cs, x = carry
        u, cs, info = ctrl.step(cs, x, flag)
        return (cs, dynamics(x, u)), {"u": u, "plan": cs.plan, "temperature": cs.temperature,
                                      "fallback": info.fallback, "costs": info.costs, "weights": info.weights}

    out = jax.jit(lambda s, f: jax.lax.scan(body, (s, jnp.asarray(X0)), f)[1])(state, jnp.asarray(flags, jnp.float32))
    return jax.tree.map(np.asarray, out)


def check_never_nan(out, expected_fallback):
    assert np.all(np.isfinite(out["u"]))
    assert np.all(np.isfinite(out["plan"]))  # the plan carried in the state
    assert np.all(np.isfinite(out["temperature"])) and np.all(out["temperature"] > 0)
    np.testing.assert_array_equal(out["fallback"], expected_fallback)
    # The fallback flag is exactly "no sample has a finite cost" (NaN costs are reported as +inf).
    assert not np.any(np.isnan(out["costs"]))
    np.testing.assert_array_equal(out["fallback"], ~np.any(np.isfinite(out["costs"]), axis=1))
    w = out["weights"]
    assert np.all(w[out["fallback"]] == 0.0)
    assert np.all(w[~np.isfinite(out["costs"])] == 0.0)
    # float32 weights of 24 samples sum to 1 up to a few ulps each.
    np.testing.assert_allclose(w[~out["fallback"]].sum(axis=1), 1.0, rtol=1e-5)


# Each case: (ancillary controllers, controller options, indices of the bad ancillary samples).
def _late_nan(x, t, params):
    return jnp.where(t > 5, jnp.nan, pd(x, t, params))


def _integrator_going_nan(x, t, params, integral):
    integral = integral + (1.0 - x[0]) * DT
    integral = jnp.where(t >= 3, jnp.nan, integral)  # the state goes NaN at horizon step 3 (and stays NaN)
    return jnp.array([3.0 * (1.0 - x[0]) - 2.0 * x[1] + 0.5 * integral]), integral


ANCILLARY_CASES = {
    "a-feedback-always-nan": ((FeedbackPolicy(lambda x, t, p: jnp.full((1,), jnp.nan), "nan"),
                               FeedbackPolicy(pd, "pd")), {}, [0]),
    "b-feedback-nan-after-step-5": ((FeedbackPolicy(_late_nan, "late_nan"), FeedbackPolicy(pd, "pd")), {}, [0]),
    "c-feedback-inf-unbounded": ((FeedbackPolicy(lambda x, t, p: jnp.array([jnp.inf]), "inf"),
                                  FeedbackPolicy(pd, "pd")), {"bounded": False}, [0]),
    "d-stateful-state-goes-nan": ((FeedbackPolicy(_integrator_going_nan, "pi", init=lambda x0, p: jnp.zeros(())),
                                   FeedbackPolicy(pd, "pd")), {}, [0]),
    "e-open-loop-nan-and-inf": ((OpenLoop(lambda x0, p: jnp.full((T, 1), jnp.nan), "nan_seq"),
                                 OpenLoop(lambda x0, p: jnp.full((T, 1), jnp.inf), "inf_seq"),
                                 FeedbackPolicy(pd, "pd")), {}, [0, 1]),
}


@pytest.mark.parametrize("name", list(ANCILLARY_CASES))
def test_bad_ancillary_sample_is_excluded_and_the_others_drive_the_plan(name):
    ancillary, options, bad = ANCILLARY_CASES[name]
    ctrl = make(ancillary, **options)
    state0 = ctrl.init(jax.random.key(0))
    flags = np.zeros(STEPS)
    eager, traced = run_eager(ctrl, state0, flags), run_scan(ctrl, state0, flags)
    good = [j for j in range(len(ancillary)) if j not in bad]
    for out in (eager, traced):
        check_never_nan(out, np.zeros(STEPS, bool))
        assert np.all(np.isposinf(out["costs"][:, bad])) and np.all(out["weights"][:, bad] == 0.0)
        assert np.all(np.isfinite(out["costs"][:, good]))  # the good ancillary sample still counts
        assert np.all(np.isfinite(out["costs"][:, len(ancillary):]))  # and so do the plan and Gaussian ones
    # Eager: the bad sample's recorded inputs are finite placeholders, and the new plan is the weighted
    # average of the recorded samples (float32 average of 24: measured <= 3e-7 apart).
    assert np.all(np.isfinite(eager["sampled"]))
    np.testing.assert_allclose(eager["new_plan"], np.einsum("sk,sktm->stm", eager["weights"], eager["sampled"]),
                               rtol=1e-4, atol=1e-6)
    # The scan is the same closed loop (float32, 12 steps: measured <= 8e-7 apart).
    np.testing.assert_allclose(traced["u"], eager["u"], rtol=1e-4, atol=1e-5)


def test_nan_cost_for_every_sample_falls_back_to_the_previous_plan():
    ctrl = make(cost=lambda x, u, t, p: jnp.nan * x[0])
    plan0 = np.linspace(-0.5, 0.5, T)[:, None]
    state0 = ctrl.init(jax.random.key(0), plan=plan0)
    flags = np.zeros(STEPS)
    for out in (run_eager(ctrl, state0, flags), run_scan(ctrl, state0, flags)):
        check_never_nan(out, np.ones(STEPS, bool))
        assert np.all(np.isposinf(out["costs"]))
        # Every step applies the previous plan's first input: the initial plan shifted k times, its last
        # input repeated once the horizon runs out ("repeat" fill).
        np.testing.assert_allclose(out["u"][:, 0], plan0[np.minimum(np.arange(STEPS), T - 1), 0], rtol=1e-6)
        np.testing.assert_allclose(out["temperature"], 0.1, rtol=1e-6)  # lambda is not updated on fallback


def test_nan_dynamics_for_some_samples_excludes_only_those():
    def nan_above(x, u, params=None):
        return jnp.where(u[0] > 0.9, jnp.nan, dynamics(x, u))  # the model fails for u > 0.9

    ctrl = make(dynamics=nan_above)
    state0 = ctrl.init(jax.random.key(1))
    flags = np.zeros(STEPS)
    eager, traced = run_eager(ctrl, state0, flags), run_scan(ctrl, state0, flags)
    for out in (eager, traced):
        check_never_nan(out, np.zeros(STEPS, bool))
        # Every step has failed rollouts and valid ones (about (P(u < 0.9))^10 ~ 1/3 of them are valid).
        assert np.all(np.any(np.isposinf(out["costs"]), axis=1)) and np.all(np.any(np.isfinite(out["costs"]), axis=1))
    # Each valid sample kept u <= 0.9 at every step, so does their average: the plan never enters the NaN region.
    assert np.all(eager["new_plan"] <= 0.9 + 1e-6)
    np.testing.assert_allclose(traced["u"], eager["u"], rtol=1e-4, atol=1e-5)


def test_fallback_exactly_on_the_steps_where_nothing_is_valid():
    # The cost is NaN for every sample on the flagged steps only (params is the flag).
    ctrl = make(cost=lambda x, u, t, p: jnp.where(p > 0, jnp.nan, cost(x, u, t)),
                ancillary=(FeedbackPolicy(pd, "pd"),))
    flags = np.array([0, 0, 1, 0, 1, 1, 0, 0, 0, 1, 0, 0], np.float32)
    state0 = ctrl.init(jax.random.key(2))
    eager, traced = run_eager(ctrl, state0, flags), run_scan(ctrl, state0, flags)
    for out in (eager, traced):
        check_never_nan(out, flags > 0)
        # A fallback step applies the first input of the plan it was given (the last step's plan, shifted).
        for k in np.flatnonzero(flags[1:] > 0) + 1:
            np.testing.assert_allclose(out["u"][k], out["plan"][k - 1][0], rtol=1e-6)
    np.testing.assert_allclose(traced["u"], eager["u"], rtol=1e-4, atol=1e-5)


def test_feedback_inf_with_bounded_inputs_is_excluded_like_an_open_loop_inf():
    # The controller's docstring: "a sample whose inputs are not all finite (an ancillary policy
    # returned NaN or inf ...) is excluded (cost +inf, weight 0)".
    ctrl = make((FeedbackPolicy(lambda x, t, p: jnp.array([jnp.inf]), "inf"), FeedbackPolicy(pd, "pd")))
    _, _, info = ctrl.step(ctrl.init(jax.random.key(0)), X0)
    assert np.isposinf(info.costs[0]) and info.weights[0] == 0.0


def test_stateful_policy_whose_state_goes_nan_is_excluded_even_with_finite_inputs():
    # The policy's output stays finite, but its internal state is NaN from horizon step 3 on: broken.
    def policy(x, t, p, s):
        s = jnp.where(t >= 3, jnp.nan, s + 1.0)
        return jnp.array([0.5]), s

    ctrl = make((FeedbackPolicy(policy, "drifting", init=lambda x0, p: jnp.zeros(())), FeedbackPolicy(pd, "pd")))
    _, _, info = ctrl.step(ctrl.init(jax.random.key(0)), X0)
    assert np.isposinf(info.costs[0]) and info.weights[0] == 0.0
    assert np.isfinite(info.costs[1]) and not info.fallback


# ------------------------------------------------------------------ trace-time checks
def point_dynamics(x, u, params=None):
    return x + DT * u


def point_cost(x, u, t, params=None):
    return jnp.sum((x - 1.0) ** 2)


def test_feedback_policy_of_the_wrong_shape_is_named_at_the_first_step():
    for policy, name in ((lambda x, t, p: jnp.zeros(2), "wide"), (lambda x, t, p: jnp.zeros((2, 1)), "matrix")):
        ctrl = make((FeedbackPolicy(policy, name),))
        state = ctrl.init(jax.random.key(0))
        with pytest.raises(ValueError, match=f"FeedbackPolicy '{name}' must return one input of shape \\(1,\\)"):
            ctrl.step(state, X0)
        with pytest.raises(ValueError, match=f"FeedbackPolicy '{name}'"):
            jax.jit(ctrl.step)(state, jnp.asarray(X0))  # traced: the same check, at trace time


def test_scalar_feedback_input_only_when_m_is_1():
    ctrl = make((FeedbackPolicy(lambda x, t, p: 0.3 - x[0], "scalar"),))
    _, _, info = ctrl.step(ctrl.init(jax.random.key(0)), X0)
    # Hand-rolled: x0 = 0, so u_0 = 0.3; then position grows by DT * velocity = 0 at step 1: u_1 = 0.3.
    np.testing.assert_allclose(info.sampled_controls[0, :2, 0], [0.3, 0.3], rtol=1e-6)
    assert np.isfinite(info.costs[0])
    cfg = MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=2)
    ctrl2 = Controller(cfg, point_dynamics, point_cost, ancillary=(FeedbackPolicy(lambda x, t, p: x[0], "scalar2"),))
    with pytest.raises(ValueError, match=r"FeedbackPolicy 'scalar2'.*a scalar is accepted only when m = 1"):
        ctrl2.step(ctrl2.init(jax.random.key(0)), np.zeros(2))
    wide = Controller(cfg, point_dynamics, point_cost, ancillary=(FeedbackPolicy(lambda x, t, p: jnp.zeros(3), "w3"),))
    with pytest.raises(ValueError, match=r"FeedbackPolicy 'w3' must return one input of shape \(2,\)"):
        wide.step(wide.init(jax.random.key(0)), np.zeros(2))


def test_stateful_policy_state_of_another_shape_is_named():
    bad_state = FeedbackPolicy(lambda x, t, p, s: (pd(x, t, p), jnp.zeros(2)), "grows",
                               init=lambda x0, p: jnp.zeros(()))
    ctrl = make((bad_state,))
    with pytest.raises(ValueError, match="FeedbackPolicy 'grows': the policy state it returns must have"):
        ctrl.step(ctrl.init(jax.random.key(0)), X0)
    no_tuple = FeedbackPolicy(lambda x, t, p, s: pd(x, t, p), "untupled", init=lambda x0, p: jnp.zeros(()))
    ctrl = make((no_tuple,))
    with pytest.raises(ValueError, match=r"FeedbackPolicy 'untupled' is stateful .* must return \(u, state\)"):
        ctrl.step(ctrl.init(jax.random.key(0)), X0)


@pytest.mark.parametrize("temperature", [0.05, 5.0])
def test_initial_temperature_outside_the_eta_band_clip_range_raises(temperature):
    rule = EtaBand(2, 5, min_temperature=0.1, max_temperature=2.0)
    with pytest.raises(ValueError, match=r"outside the temperature rule's clip range \[0.1, 2.0\]"):
        MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, temperature=temperature,
                   temperature_rule=rule)
    MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, temperature=0.1, temperature_rule=rule)  # edge


def test_classic_weighting_with_eta_band_warns():
    with pytest.warns(UserWarning, match="FixedTemperature"):
        MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, weighting="classic",
                   temperature_rule=EtaBand(2, 5))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, weighting="classic",
                   temperature_rule=FixedTemperature())

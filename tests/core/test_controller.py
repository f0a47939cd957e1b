"""Behaviour of Controller.step: sampling layout, bounds, determinism, transformations, errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi import Controller, EtaBand, FeedbackPolicy, MPPIConfig, OpenLoop, constant, run_episode

DT = 0.1


def dynamics(x, u, params=None):
    """Double integrator: x = [position, velocity], u = [acceleration]."""
    return jnp.stack([x[0] + DT * x[1], x[1] + DT * u[0]])


def dynamics_np(x, u):
    return np.array([x[0] + DT * x[1], x[1] + DT * u[0]])


def cost(x, u, t, params=None):
    goal = 1.0 if params is None else params
    return (x[0] - goal) ** 2 + 0.1 * x[1] ** 2 + 0.01 * u[0] ** 2


def cost_np(x, u, goal=1.0):
    return (x[0] - goal) ** 2 + 0.1 * x[1] ** 2 + 0.01 * u[0] ** 2


def pd(x, t, params):
    return jnp.array([2.0 * (1.0 - x[0]) - 1.5 * x[1]])


def integrating(x, t, params, integral):
    integral = integral + (1.0 - x[0]) * DT
    return jnp.array([3.0 * (1.0 - x[0]) - 2.0 * x[1] + 0.5 * integral]), integral


def make(K=64, T=20, ancillary=(), **kw):
    kw.setdefault("lower", -1.0)
    kw.setdefault("upper", 1.0)
    cfg = MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, noise_cov=0.5, **kw)
    return Controller(cfg, dynamics, cost, ancillary=ancillary)


X0 = jnp.array([0.0, 0.0])


def rollout_policy_np(policy, x0, T, lo=-1.0, hi=1.0, integral=None):
    x, us, xs = np.asarray(x0, np.float64), [], [np.asarray(x0)]
    for t in range(T):
        if integral is None:
            u = np.asarray(policy(jnp.asarray(x, jnp.float32), t, None))
        else:
            u, integral = policy(jnp.asarray(x, jnp.float32), t, None, integral)
            u = np.asarray(u)
        u = np.clip(u, lo, hi)
        x = dynamics_np(x, u)
        us.append(u)
        xs.append(x)
    return np.array(us), np.array(xs)


def test_first_J_samples_are_the_ancillary_closed_loop_rollouts():
    anc = (
        FeedbackPolicy(pd, "pd"),
        FeedbackPolicy(integrating, "pi", init=lambda x0, p: jnp.zeros(())),
        constant([0.0], "brake"),
        OpenLoop(lambda x0, p: jnp.linspace(-2.0, 2.0, 20)[:, None], "ramp"),
    )
    ctrl = make(ancillary=anc, record_samples=True)
    x0 = jnp.array([0.3, -0.2])
    _, _, info = ctrl.step(ctrl.init(jax.random.key(0)), x0)
    us, xs = rollout_policy_np(pd, x0, 20)
    np.testing.assert_allclose(info.sampled_controls[0], us, atol=1e-5)
    np.testing.assert_allclose(info.sampled_states[0], xs, atol=1e-5)
    us, xs = rollout_policy_np(integrating, x0, 20, integral=jnp.zeros(()))
    np.testing.assert_allclose(info.sampled_controls[1], us, atol=1e-5)
    np.testing.assert_allclose(info.sampled_states[1], xs, atol=1e-5)
    np.testing.assert_allclose(info.sampled_controls[2], np.zeros((20, 1)))
    np.testing.assert_allclose(info.sampled_controls[3], np.clip(np.linspace(-2, 2, 20), -1, 1)[:, None], atol=1e-6)
    # Sample J is the shifted plan itself; the rest are Gaussian around it.
    np.testing.assert_allclose(info.sampled_controls[4], np.zeros((20, 1)))
    assert ctrl.source_names == ("pd", "pi", "brake", "ramp", "plan", "gaussian")
    np.testing.assert_array_equal(info.sources, [0, 1, 2, 3, 4] + [5] * 59)
    np.testing.assert_allclose(info.shares[:4], info.weights[:4], rtol=1e-6)
    np.testing.assert_allclose(float(info.shares.sum()), 1.0, rtol=1e-5)
    # Each rollout's cost is the sum of its running costs.
    for k in (0, 1, 10):
        s = sum(cost_np(info.sampled_states[k][t + 1], info.sampled_controls[k][t]) for t in range(20))
        np.testing.assert_allclose(info.costs[k], s, rtol=1e-4)


def test_gaussian_samples_have_the_sampling_covariance():
    cov = np.array([[0.5, 0.2], [0.2, 0.3]])

    def dyn2(x, u, p):
        return x + DT * u

    cfg = MPPIConfig(horizon=10, num_samples=4000, state_dim=2, control_dim=2, noise_cov=cov, record_samples=True)
    ctrl = Controller(cfg, dyn2, lambda x, u, t, p: jnp.sum(x**2))
    plan = jnp.tile(jnp.array([0.3, -0.1]), (10, 1))
    _, _, info = ctrl.step(ctrl.init(jax.random.key(3), plan=plan), jnp.zeros(2))
    v = np.asarray(info.sampled_controls[1:])  # [K-1, T, m], sample 0 is the plan
    eps = (v - np.asarray(plan)[None]).reshape(-1, 2)
    np.testing.assert_allclose(eps.mean(0), 0.0, atol=0.02)
    np.testing.assert_allclose(np.cov(eps.T), cov, atol=0.02)


def test_controls_stay_within_bounds():
    lo, hi = np.array([-0.3]), np.array([0.7])
    ctrl = make(K=128, lower=lo, upper=hi, record_samples=True, ancillary=(constant([5.0], "far"),))
    state = ctrl.init(jax.random.key(0))
    x = np.array([3.0, 0.0])
    for _ in range(5):
        u, state, info = ctrl.step(state, x)
        for arr in (u, info.plan, info.sampled_controls, state.plan):
            assert np.all(np.asarray(arr) >= lo - 1e-7) and np.all(np.asarray(arr) <= hi + 1e-7)
        x = dynamics_np(x, np.asarray(u))


def test_same_key_same_result_other_key_other_result():
    ctrl = make(ancillary=(FeedbackPolicy(pd, "pd"),))
    a = ctrl.step(ctrl.init(jax.random.key(7)), X0)
    b = ctrl.step(ctrl.init(jax.random.key(7)), X0)
    c = ctrl.step(ctrl.init(jax.random.key(8)), X0)
    strip = lambda out: jax.tree.map(lambda v: jax.random.key_data(v) if jnp.issubdtype(v.dtype, jax.dtypes.prng_key) else v, out)
    jax.tree.map(np.testing.assert_array_equal, strip(a), strip(b))
    assert not np.allclose(a[2].costs, c[2].costs)


def test_jit_equals_no_jit():
    # a short horizon: without jit every op of every rollout step is dispatched on its own
    ctrl = make(T=5, ancillary=(FeedbackPolicy(pd, "pd"),), temperature_rule=EtaBand(2, 5))
    state = ctrl.init(jax.random.key(0))
    u_jit, s_jit, i_jit = ctrl.step(state, X0, 1.0)
    with jax.disable_jit():
        u_eager, s_eager, i_eager = ctrl._step(state, X0, 1.0)
    np.testing.assert_allclose(u_jit, u_eager, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(i_jit.costs, i_eager.costs, rtol=1e-4)
    np.testing.assert_allclose(s_jit.temperature, s_eager.temperature, rtol=1e-5)


def test_no_recompilation_on_later_calls():
    traces = []

    def counting_cost(x, u, t, params):
        traces.append(1)  # runs only while JAX traces the step
        return cost(x, u, t, params)

    ctrl = Controller(make().config, dynamics, counting_cost, ancillary=(FeedbackPolicy(pd, "pd"),))
    state = ctrl.init(jax.random.key(0))
    _, state, _ = ctrl.step(state, X0, 1.0)
    traced = len(traces)
    assert traced > 0
    # New states (JAX or float64 NumPy), temperatures, keys and params values reuse the compilation.
    for x, goal in ((np.array([0.1, 0.0]), 0.5), (jnp.array([0.2, 0.1]), 2.0), ([0.0, 0.3], 1.5)):
        _, state, _ = ctrl.step(state, x, goal)
    assert len(traces) == traced


def test_vmap_equals_a_loop():
    ctrl = make(ancillary=(FeedbackPolicy(pd, "pd"),))
    keys = jax.random.split(jax.random.key(0), 3)
    xs = jnp.array([[0.0, 0.0], [0.5, 0.1], [-1.0, 0.3]])
    states = jax.vmap(ctrl.init)(keys)
    u_v, s_v, i_v = jax.jit(jax.vmap(ctrl.step))(states, xs)
    for i in range(3):
        u, s, info = ctrl.step(ctrl.init(keys[i]), xs[i])
        np.testing.assert_allclose(u_v[i], u, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(i_v.weights[i], info.weights, rtol=1e-4, atol=1e-7)
        np.testing.assert_allclose(s_v.plan[i], s.plan, rtol=1e-5, atol=1e-6)


def test_scan_episode_equals_a_python_loop():
    ctrl = make(ancillary=(FeedbackPolicy(pd, "pd"),), temperature_rule=EtaBand(2, 5))
    state0 = ctrl.init(jax.random.key(4))
    ep = jax.jit(lambda s: run_episode(ctrl, s, X0, 15))(state0)
    state, x = state0, X0
    for k in range(15):
        u, state, _ = ctrl.step(state, x)
        np.testing.assert_allclose(ep.controls[k], u, rtol=1e-4, atol=1e-5)
        x = dynamics(x, u)
    np.testing.assert_allclose(ep.states[-1], x, rtol=1e-4, atol=1e-5)
    # The recorded controller states replay a step exactly.
    k = 9
    replay_state = jax.tree.map(lambda a: a[k], ep.controller_states)
    u, _, _ = ctrl.step(replay_state, ep.states[k])
    np.testing.assert_allclose(u, ep.controls[k], rtol=1e-5, atol=1e-6)


def test_shift_fill_and_temperature_in_state():
    for fill, last in [("repeat", None), ("zero", 0.0), ((0.25,), 0.25)]:
        ctrl = make(shift_fill=fill, temperature_rule=EtaBand(2, 5))
        u, state, info = ctrl.step(ctrl.init(jax.random.key(0)), X0)
        np.testing.assert_allclose(state.plan[:-1], info.plan[1:])
        expected = info.plan[-1] if last is None else jnp.array([last])
        np.testing.assert_allclose(state.plan[-1], expected)
        eta = float(info.eta)
        factor = 0.9 if eta > 5 else (1.2 if eta < 2 else 1.0)
        np.testing.assert_allclose(state.temperature, 0.1 * factor, rtol=1e-6)
        assert int(state.step) == 1


def test_all_infinite_costs_fall_back_to_the_shifted_plan():
    cfg = MPPIConfig(horizon=10, num_samples=16, state_dim=2, control_dim=1, lower=-1, upper=1)
    ctrl = Controller(cfg, dynamics, lambda x, u, t, p: jnp.inf)
    plan = jnp.linspace(-0.5, 0.5, 10)[:, None]
    u, state, info = ctrl.step(ctrl.init(jax.random.key(0), plan=plan), X0)
    assert bool(info.fallback)
    np.testing.assert_allclose(u, plan[0])
    np.testing.assert_allclose(info.plan, plan)
    np.testing.assert_allclose(state.plan[:-1], plan[1:])
    assert float(info.weights.sum()) == 0.0
    np.testing.assert_allclose(state.temperature, 0.1)


def test_nan_costs_and_nan_state_inside_jit_never_give_nan():
    ctrl = Controller(
        MPPIConfig(horizon=10, num_samples=16, state_dim=2, control_dim=1, lower=-1, upper=1),
        dynamics,
        lambda x, u, t, p: jnp.where(u[0] > 0, jnp.nan, x[0] ** 2),
    )
    u, _, info = ctrl.step(ctrl.init(jax.random.key(0)), X0)
    assert np.isfinite(float(u[0])) and not bool(info.fallback)
    assert np.all(np.asarray(info.weights)[np.isinf(np.asarray(info.costs))] == 0)
    # A NaN state can only be caught eagerly; traced (under jit) it yields the fallback plan.
    u, _, info = jax.jit(ctrl.step)(ctrl.init(jax.random.key(0)), jnp.array([jnp.nan, 0.0]))
    assert bool(info.fallback) and np.all(np.isfinite(np.asarray(u)))


def test_nan_from_an_ancillary_policy_is_ignored():
    bad = OpenLoop(lambda x0, p: jnp.full((20, 1), jnp.nan), "bad")
    ctrl = make(ancillary=(bad,))
    u, _, info = ctrl.step(ctrl.init(jax.random.key(0)), X0)
    assert np.isfinite(float(u[0])) and float(info.weights[0]) == 0.0 and np.isinf(float(info.costs[0]))


def test_classic_weighting_equals_numpy_evaluation_of_the_paper_formula():
    sigma_s, sigma = 0.5, 0.3
    cfg = MPPIConfig(
        horizon=12, num_samples=40, state_dim=2, control_dim=1, noise_cov=sigma_s, natural_cov=sigma,
        lower=-1.0, upper=1.0, temperature=0.5, weighting="classic", record_samples=True,
    )
    ctrl = Controller(cfg, dynamics, cost)
    plan = np.linspace(-0.4, 0.6, 12)[:, None]
    x0 = np.array([0.2, -0.1])
    _, _, info = ctrl.step(ctrl.init(jax.random.key(2), plan=plan), x0)
    V = np.asarray(info.sampled_controls, np.float64)  # clipped samples [K, T, 1]
    S = np.zeros(40)
    for k in range(40):
        x = x0.copy()
        for t in range(12):
            x = dynamics_np(x, V[k, t])
            S[k] += cost_np(x, V[k, t])
    lam = 0.5
    eps = V - plan[None]
    u = plan[None]
    control = lam / 2 * np.sum(u * u / sigma + 2 * u * eps / sigma + eps * eps * (1 / sigma - 1 / sigma_s), axis=(1, 2))
    total = S + control
    w = np.exp(-(total - total.min()) / lam)
    w /= w.sum()
    np.testing.assert_allclose(info.costs, S, rtol=1e-4)
    np.testing.assert_allclose(info.control_costs, control, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(info.weights, w, rtol=2e-3, atol=1e-6)
    np.testing.assert_allclose(info.plan, np.einsum("k,ktm->tm", w, V), rtol=1e-3, atol=1e-5)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(num_samples=3), "K must be at least J \\+ 1"),
        (dict(lower=1.0, upper=-1.0), "above upper bound"),
        (dict(temperature=0.0), "temperature"),
        (dict(temperature=-1.0), "temperature"),
        (dict(noise_cov=-1.0), "positive definite"),
        (dict(noise_cov=[1.0, 2.0]), "noise_cov"),
        (dict(noise_cov=np.array([[1.0, 2.0], [2.0, 1.0]])), "noise_cov"),
        (dict(lower=[0.0, 1.0]), "lower must be a scalar or have shape"),
        (dict(temperature_rule=EtaBand(eta_min=6, eta_max=5)), "eta_min"),
        (dict(weighting="fancy"), "weighting"),
        (dict(horizon=0), "horizon"),
        (dict(natural_cov=1.0), "natural_cov only matters"),
        (dict(dtype="float64"), "jax_enable_x64"),
        (dict(shift_fill="wrap"), "shift_fill"),
        (dict(sampler="white"), "sampler"),
        (dict(sampler=object()), "Sampler method"),
    ],
)
def test_bad_configuration_raises_a_clear_error(kwargs, match):
    anc = (constant([0.0], "a"), constant([0.0], "b"), constant([1.0], "c"))
    with pytest.raises(ValueError, match=match):
        base = dict(horizon=10, num_samples=16, state_dim=2, control_dim=1)
        base.update(kwargs)
        Controller(MPPIConfig(**base), dynamics, cost, ancillary=anc)


def test_bad_call_inputs_raise_clear_errors():
    ctrl = make()
    state = ctrl.init(jax.random.key(0))
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        ctrl.step(state, jnp.zeros(3))
    with pytest.raises(ValueError, match="NaN or inf"):
        ctrl.step(state, np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="plan must have shape"):
        ctrl.init(jax.random.key(0), plan=jnp.zeros((5, 1)))
    with pytest.raises(ValueError, match="unique"):
        make(ancillary=(constant([0.0], "x"), constant([1.0], "x")))
    bad_model = Controller(ctrl.config, lambda x, u, p: x[:1], cost)
    with pytest.raises(ValueError, match="dynamics"):
        bad_model.step(bad_model.init(jax.random.key(0)), X0)
    bad_cost = Controller(ctrl.config, dynamics, lambda x, u, t, p: x)
    with pytest.raises(ValueError, match="running_cost"):
        bad_cost.step(bad_cost.init(jax.random.key(0)), X0)
    bad_seq = make(ancillary=(OpenLoop(lambda x0, p: jnp.zeros((3, 1)), "short"),))
    with pytest.raises(ValueError, match="OpenLoop 'short'"):
        bad_seq.step(bad_seq.init(jax.random.key(0)), X0)

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from biased_mppi.core.weighting import classic_control_cost, normalized_weights

# The property tests draw many lengths K: jitted, each K compiles one program (op by op, every primitive).
jitted_weights = jax.jit(normalized_weights)
costs_strategy = st.lists(st.floats(-1e3, 1e3, allow_nan=False, width=32), min_size=1, max_size=64)


def test_hand_derived_weights_for_three_costs():
    # S = [0, ln 2, ln 4] at lambda = 1: unnormalised exp(-S) = [1, 1/2, 1/4], eta = 7/4.
    w, eta, ok = normalized_weights(jnp.array([0.0, np.log(2.0), np.log(4.0)]), 1.0)
    np.testing.assert_allclose(w, [4 / 7, 2 / 7, 1 / 7], rtol=1e-6)
    np.testing.assert_allclose(eta, 1.75, rtol=1e-6)
    assert bool(ok)
    # Same costs shifted by 10 and lambda = 2: exp(-[0, ln2, ln4]/2) = [1, 1/sqrt2, 1/2].
    w, eta, _ = normalized_weights(jnp.array([10.0, 10 + np.log(2.0), 10 + np.log(4.0)]), 2.0)
    expected = np.array([1.0, 2**-0.5, 0.5])
    np.testing.assert_allclose(w, expected / expected.sum(), rtol=1e-6)
    np.testing.assert_allclose(eta, expected.sum(), rtol=1e-6)


@settings(max_examples=60, deadline=None)
@given(costs=costs_strategy, temperature=st.floats(1e-2, 1e3), shift=st.floats(-1e3, 1e3))
def test_weights_are_a_distribution_invariant_to_a_constant(costs, temperature, shift):
    c = np.asarray(costs, np.float32)
    w, eta, ok = jitted_weights(c, temperature)
    w2, _, _ = jitted_weights(c + np.float32(shift), temperature)
    assert bool(ok)
    assert np.all(np.asarray(w) >= 0)
    np.testing.assert_allclose(float(jnp.sum(w)), 1.0, rtol=1e-5)
    assert 1.0 - 1e-5 <= float(eta) <= len(costs) + 1e-3
    np.testing.assert_allclose(w, w2, atol=2e-3)


@settings(max_examples=40, deadline=None)
@given(costs=st.lists(st.floats(-100, 100, width=32), min_size=2, max_size=32, unique=True))
def test_limits_argmin_and_uniform(costs):
    c = np.asarray(costs, np.float32)
    if np.sort(c)[1] - np.sort(c)[0] < 1e-2:
        return  # a near-tie has no single argmin
    w_cold, _, _ = jitted_weights(c, 1e-4)
    assert int(np.argmax(w_cold)) == int(np.argmin(c))
    np.testing.assert_allclose(float(w_cold.max()), 1.0, atol=1e-4)
    w_hot, eta, _ = jitted_weights(c, 1e8)
    np.testing.assert_allclose(w_hot, np.full(len(c), 1 / len(c)), rtol=1e-4)
    np.testing.assert_allclose(eta, len(c), rtol=1e-4)


def test_degenerate_costs():
    w, eta, ok = normalized_weights(jnp.array([jnp.nan, 1.0, jnp.inf]), 1.0)
    np.testing.assert_allclose(w, [0.0, 1.0, 0.0])
    w, eta, ok = normalized_weights(jnp.array([jnp.inf, jnp.nan, jnp.inf]), 1.0)
    assert not bool(ok) and float(eta) == 0.0 and np.all(np.asarray(w) == 0.0)
    w, _, ok = normalized_weights(jnp.array([-jnp.inf, 3.0, -jnp.inf]), 1.0)
    assert bool(ok)
    np.testing.assert_allclose(w, [0.5, 0.0, 0.5])


def test_classic_control_cost_matches_the_formula():
    rng = np.random.default_rng(0)
    T, m, K = 4, 2, 5
    plan = rng.normal(size=(T, m))
    eps = rng.normal(size=(T, m, K))
    a = rng.normal(size=(m, m))
    sigma = a @ a.T + np.eye(m)
    sigma_s = 2.0 * sigma
    lam = 0.7
    P, Ps = np.linalg.inv(sigma), np.linalg.inv(sigma_s)
    expected = np.zeros(K)
    for k in range(K):
        for t in range(T):
            u, e = plan[t], eps[t, :, k]
            expected[k] += u @ P @ u + 2 * u @ P @ e + e @ (P - Ps) @ e
    expected *= lam / 2
    got = classic_control_cost(jnp.asarray(plan), jnp.asarray(eps), lam, jnp.asarray(P), jnp.asarray(Ps))
    np.testing.assert_allclose(got, expected, rtol=1e-5)
    got_same = classic_control_cost(jnp.asarray(plan), jnp.asarray(eps), lam, jnp.asarray(P), None)
    expected_same = lam / 2 * np.array(
        [sum(plan[t] @ P @ plan[t] + 2 * plan[t] @ P @ eps[t, :, k] for t in range(T)) for k in range(K)]
    )
    np.testing.assert_allclose(got_same, expected_same, rtol=1e-5)

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi import numerics
from biased_mppi.core.noise import standard_normal


def test_fast_sin_cos_match_numpy():
    x = np.linspace(-1000, 1000, 400_001, dtype=np.float32)
    for fast, exact in [(numerics.sin, np.sin), (numerics.cos, np.cos)]:
        err = np.abs(np.asarray(jax.jit(fast)(x), np.float64) - exact(x.astype(np.float64)))
        assert err.max() < 2e-7 * max(1.0, 1.0)


def test_wrap_angle():
    x = np.array([0.0, 3.0, 4.0, -4.0, 7.0, 100.0], np.float32)
    w = np.asarray(numerics.wrap_angle(x))
    assert np.all(np.abs(w) <= np.pi + 1e-6)
    np.testing.assert_allclose(np.cos(w), np.cos(x), atol=1e-5)
    np.testing.assert_allclose(np.sin(w), np.sin(x), atol=1e-5)


@pytest.mark.parametrize("generator", ["hash", "jax"])
def test_noise_is_standard_normal(generator):
    z = np.asarray(standard_normal(jax.random.key(0), (101, 3, 1000), generator), np.float64)
    assert z.shape == (101, 3, 1000)
    flat = z.ravel()
    assert abs(flat.mean()) < 0.01
    assert abs(flat.std() - 1.0) < 0.01
    assert abs(np.mean(flat**3)) < 0.03
    assert abs(np.mean(flat**4) - 3.0) < 0.06
    # Empirical CDF against the normal CDF at a few points (Kolmogorov distance).
    from math import erf, sqrt

    for q in [-2.5, -1.0, 0.0, 0.5, 2.0]:
        assert abs(np.mean(flat <= q) - 0.5 * (1 + erf(q / sqrt(2)))) < 0.005
    # No correlation between neighbouring samples along any axis, nor between the cos/sin halves.
    for axis in range(3):
        a = np.moveaxis(z, axis, 0)
        r = np.corrcoef(a[:-1].ravel(), a[1:].ravel())[0, 1]
        assert abs(r) < 0.02
    r = np.corrcoef(z[:50].ravel(), z[51:101].ravel())[0, 1]
    assert abs(r) < 0.02


@pytest.mark.parametrize("generator", ["hash", "jax"])
def test_noise_keys(generator):
    a = standard_normal(jax.random.key(1), (50, 1, 100), generator)
    b = standard_normal(jax.random.key(1), (50, 1, 100), generator)
    c = standard_normal(jax.random.key(2), (50, 1, 100), generator)
    np.testing.assert_array_equal(a, b)
    assert abs(np.corrcoef(np.ravel(a), np.ravel(c))[0, 1]) < 0.05
    assert not np.allclose(a, c)


def test_noise_odd_leading_axis():
    z = standard_normal(jax.random.key(0), (7, 2, 3), "hash")
    assert z.shape == (7, 2, 3) and bool(jnp.all(jnp.isfinite(z)))

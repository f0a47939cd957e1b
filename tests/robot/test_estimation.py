"""VelocityEstimator: the least-squares slope of the poses in a window (exact on a line, the stated noise
reduction on a noisy one), yaw unwrapped across +-pi, restarted when time goes back."""

import numpy as np
import pytest

from biased_mppi.robot import VelocityEstimator


def test_a_straight_line_gives_its_slope_exactly():
    est = VelocityEstimator(window=0.1)
    for t in np.arange(0.0, 0.5, 0.01):
        est.update(t, [1.0 + 2.0 * t, -0.5 * t])
    np.testing.assert_allclose(est.velocity(), [2.0, -0.5], atol=1e-9)
    assert est.count <= 12  # only the last window's poses (0.1 s at 100 Hz, and its edge)


def test_noise_shrinks_as_the_module_docstring_says():
    rng = np.random.default_rng(0)
    sigma, window, dt = 0.005, 0.1, 0.01
    errors = []
    for _ in range(400):
        est = VelocityEstimator(window=window)
        for t in np.arange(0.0, 0.2, dt):
            est.update(t, [1.5 * t + rng.normal(0, sigma)])
        errors.append(est.velocity()[0] - 1.5)
    n = 11  # poses in the window
    predicted = sigma * np.sqrt(12 / n) / window
    assert np.std(errors) == pytest.approx(predicted, rel=0.25)
    assert np.std(errors) < sigma * np.sqrt(2) / dt / 3  # far below the last two poses' difference


def test_the_yaw_is_unwrapped_across_pi():
    est = VelocityEstimator(window=0.2, angular=(0,))
    yaw = lambda t: (3.0 + 1.0 * t + np.pi) % (2 * np.pi) - np.pi  # noqa: E731 - wraps at t ~ 0.14 s
    for t in np.arange(0.0, 0.3, 0.01):
        unwrapped = est.update(t, [yaw(t)])
    assert est.velocity()[0] == pytest.approx(1.0, abs=1e-6)
    assert unwrapped[0] == pytest.approx(3.0 + 0.29, abs=1e-9)


def test_too_few_poses_give_zero_and_time_going_back_restarts():
    est = VelocityEstimator(window=0.1)
    assert est.velocity().shape == (0,)
    est.update(0.0, [0.0, 0.0])
    np.testing.assert_array_equal(est.velocity(), [0.0, 0.0])
    est.update(0.01, [0.1, 0.0])
    assert est.velocity()[0] == pytest.approx(10.0)
    est.update(0.005, [5.0, 5.0])  # a restarted publisher's clock
    assert est.count == 1
    np.testing.assert_array_equal(est.velocity(), [0.0, 0.0])
    with pytest.raises(ValueError, match="window must be positive"):
        VelocityEstimator(window=0)
    with pytest.raises(ValueError, match="min_poses"):
        VelocityEstimator(min_poses=1)

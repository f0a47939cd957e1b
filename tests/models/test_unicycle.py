"""The unicycle model: Euler kinematics against their closed form for constant inputs, and the arc."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.models import unicycle

DT = unicycle.DT


def _rollout(x0, u, steps):
    def body(x, _):
        x = unicycle.dynamics(x, u)
        return x, x

    return np.asarray(jax.lax.scan(body, jnp.asarray(x0, jnp.float32), None, length=steps)[1], np.float64)


def _euler_closed_form(x0, v, w, k):
    """x_k of the Euler map for constant (v, w): theta_k = theta_0 + k w dt and
    p_k = p_0 + v dt sum_{j<k} (cos, sin)(theta_0 + j w dt), the sum in closed form."""
    k = np.asarray(k, np.float64)
    theta0 = x0[2]
    h = w * DT
    if abs(h) < 1e-12:
        factor, mid = k, np.full_like(k, theta0)
    else:
        factor = np.sin(k * h / 2) / np.sin(h / 2)
        mid = theta0 + (k - 1) * h / 2
    return np.stack([x0[0] + v * DT * factor * np.cos(mid), x0[1] + v * DT * factor * np.sin(mid),
                     theta0 + k * h], axis=-1)


@pytest.mark.parametrize("x0, v, w", [
    ((0.0, 0.0, 0.0), 2.0, 0.0),        # straight along +x
    ((-5.0, 1.0, 0.7), 1.5, 0.0),       # straight, oblique
    ((0.0, 0.0, 0.0), 2.0, 1.0),        # full speed, full turn
    ((1.0, -2.0, -2.5), 0.8, -0.6),     # right turn from another heading
    ((0.0, 0.0, 0.3), -1.0, 0.5),       # reversing while turning
    ((0.0, 0.0, 1.0), 0.0, 1.0),        # turning on the spot
])
def test_constant_inputs_follow_the_closed_form(x0, v, w):
    steps = 60
    xs = _rollout(x0, jnp.array([v, w], jnp.float32), steps)
    expected = _euler_closed_form(np.asarray(x0, np.float64), v, w, np.arange(1, steps + 1))
    np.testing.assert_allclose(xs, expected, atol=2e-5 * (1 + abs(v) * steps * DT))


def test_euler_polygon_lies_on_a_circle_close_to_the_continuous_arc():
    # Continuous unicycle at v = 2, w = 1 from the origin: the circle of radius 2 about (0, 2). The
    # Euler vertices are chords of a circle of radius r' = v dt / (2 sin(w dt / 2)) ~ 2.0008 about
    # (r' sin(w dt / 2), r' cos(w dt / 2)), i.e. shifted by about half a step: they never stray more
    # than one step length (v dt = 0.2 m) from the arc, and meet it again after a full turn.
    v, w = 2.0, 1.0
    steps = int(round(2 * np.pi / DT))  # 63 steps ~ one full turn
    xs = _rollout((0.0, 0.0, 0.0), jnp.array([v, w]), steps)
    h = w * DT
    radius = v * DT / (2 * np.sin(h / 2))
    centre = radius * np.array([np.sin(h / 2), np.cos(h / 2)])
    np.testing.assert_allclose(np.linalg.norm(xs[:, :2] - centre, axis=1), radius, atol=1e-4)
    t = np.arange(1, steps + 1) * DT
    arc = np.stack([2 * np.sin(t), 2 - 2 * np.cos(t)], axis=-1)
    gap = np.linalg.norm(xs[:, :2] - arc, axis=1)
    assert gap.max() < v * DT and gap[-1] < 0.01, (gap.max(), gap[-1])


def test_bounds_and_jit_and_vmap():
    assert unicycle.LOWER == (-2.0, -1.0) and unicycle.UPPER == (2.0, 1.0) and DT == 0.1
    x = jnp.array([[0.0, 0.0, 0.0], [1.0, 2.0, np.pi / 2]])
    u = jnp.array([[1.0, 0.5], [2.0, -1.0]])
    batched = jax.vmap(unicycle.dynamics)(x, u)
    looped = jnp.stack([unicycle.dynamics(x[i], u[i]) for i in range(2)])
    np.testing.assert_allclose(batched, looped, atol=1e-7)
    np.testing.assert_allclose(jax.jit(unicycle.dynamics)(x[1], u[1]), looped[1], atol=1e-7)
    # heading pi/2 at 2 m/s: 0.2 m along +y in one step
    np.testing.assert_allclose(looped[1], [1.0, 2.2, np.pi / 2 - 0.1], atol=1e-6)

"""The pendulum experiment's scenario: a short Biased-MPPI episode swings up; metric definitions."""

import math

import jax
import numpy as np

from biased_mppi.loop import Episode
from biased_mppi.paper.scenarios.qube import THETA_REF, QubeScenario


def _record(states, controls):
    """A hand-made run: plant states [N + 1, 4], inputs [N, 1], no fallbacks."""
    return Episode(states=states, controls=controls, controller_states=None, eta=None, temperature=None,
                   fallback=np.zeros(len(controls), bool), shares=None, best_cost=None)


def test_short_biased_episode_swings_up_on_a_perturbed_plant():
    sc = QubeScenario(num_steps=150)  # 3 s
    _, run = sc.episode_fn("biased", 64)
    m = sc.metrics(run(0))
    assert m["swung_up"], m
    assert m["upright_time"] < 2.0 and m["fallbacks"] == 0
    assert math.isfinite(m["total_cost"]) and m["total_effort"] > 0


def test_the_plant_depends_on_the_seed_only():
    sc = QubeScenario()
    a, b, c = sc.plant_params(3), sc.plant_params(3), sc.plant_params(4)
    assert jax.tree.all(jax.tree.map(lambda x, y: bool(x == y), a, b))
    assert not jax.tree.all(jax.tree.map(lambda x, y: bool(x == y), a, c))


def test_metrics_on_hand_made_trajectories():
    sc = QubeScenario(num_steps=100)
    n = 100
    # Upright at theta_r for the whole episode: swung up at t = 0, cost zero, effort |u| summed.
    states = np.tile([THETA_REF, 0.0, 0.0, 0.0], (n + 1, 1))
    m = sc.metrics(_record(states, np.full((n, 1), -0.5)))
    assert m["swung_up"] and m["upright_time"] == 0.0 and m["total_cost"] == 0.0
    assert m["total_effort"] == 50.0 and m["final_theta_error"] == 0.0
    # Hanging all along: never upright.
    hanging = np.tile([0.0, np.pi, 0.0, 0.0], (n + 1, 1))
    m = sc.metrics(_record(hanging, np.zeros((n, 1))))
    assert not m["swung_up"] and math.isnan(m["upright_time"])
    np.testing.assert_allclose(m["total_cost"], (n + 1) * 100 * (1 + np.pi**2), rtol=1e-5)
    # Reaches the top at step 40 and stays: upright_time 0.8 s; alpha = 2*pi counts as upright.
    states = hanging.copy()
    states[40:, 1] = 2 * np.pi
    m = sc.metrics(_record(states, np.zeros((n, 1))))
    assert abs(m["upright_time"] - 40 * 0.02) < 1e-9 and m["swung_up"]
    # Upright only for the last 41 states (less than the 1 s window): not swung up.
    states[:60, 1] = np.pi
    assert not sc.metrics(_record(states, np.zeros((n, 1))))["swung_up"]
    states[:60, 1] = 2 * np.pi
    # Falls again at the end: not swung up.
    states[-5:, 1] = 1.0
    assert not sc.metrics(_record(states, np.zeros((n, 1))))["swung_up"]
    # A diverged simulation counts as infinite cost.
    states[10, 0] = np.nan
    assert sc.metrics(_record(states, np.zeros((n, 1))))["total_cost"] == math.inf

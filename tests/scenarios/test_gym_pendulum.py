"""Task level: the gym pendulum swings up from hanging down and stays upright."""

import jax
import numpy as np

from biased_mppi.ancillary import pendulum_energy_pumping
from biased_mppi.demos import gym_pendulum as scen
from biased_mppi.models import gym_pendulum as model


def test_biased_mppi_swings_the_pendulum_up():
    # Fixed seeds, K = 16, T = 30, 8 s. Tolerance: |wrap(theta)| < 0.1 rad over the whole last second.
    ctrl = scen.make_controller("biased", 16, 30)
    episodes = scen.run_seeds(ctrl, [0, 1, 2], 160)
    m = scen.metrics(episodes)
    assert m.swung_up.all(), m.final_angle
    assert np.all(m.final_angle < 0.1)
    assert not np.asarray(episodes.fallback).any()
    # The energy controller dominates early (it pumps from the bottom), the LQR once upright.
    shares = np.asarray(episodes.shares).mean(axis=0)  # [N, P]
    names = ctrl.source_names
    assert shares[:20, names.index("energy")].mean() > shares[:20, names.index("lqr")].mean()
    assert shares[-40:, names.index("lqr")].mean() > shares[-40:, names.index("energy")].mean()


def test_classic_mppi_also_swings_up_with_enough_samples():
    episodes = scen.run_seeds(scen.make_controller("classic", 256, 30), [0], 160)
    assert scen.metrics(episodes).swung_up.all()


def test_energy_pumping_raises_the_energy_from_the_bottom():
    policy = pendulum_energy_pumping()
    x = jax.numpy.array([np.pi, 0.0])
    energies = [float(model.energy(x))]
    for t in range(60):
        x = model.dynamics(x, policy.policy(x, t, None))
        energies.append(float(model.energy(x)))
    assert energies[-1] > energies[0] + 0.8 * (model.upright_energy() - energies[0])


def test_lqr_stabilises_the_top():
    policy = scen.pendulum_lqr()
    x = jax.numpy.array([0.3, -0.5])
    for t in range(100):
        x = model.dynamics(x, policy.policy(x, t, None))
    assert abs(float(x[0])) < 1e-3 and abs(float(x[1])) < 1e-3

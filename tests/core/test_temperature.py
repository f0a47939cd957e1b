import numpy as np
import pytest

from biased_mppi import EtaBand, FixedTemperature


def test_eta_band_on_a_known_sequence():
    rule = EtaBand(eta_min=2.0, eta_max=5.0)
    lam = 1.0
    expected = []
    for eta in [10.0, 6.0, 3.0, 1.5, 1.0, 5.0, 2.0]:
        lam = float(rule.update(lam, eta))
        expected.append(lam)
    # >5 shrinks by 0.9, <2 grows by 1.2, inside (boundaries included) stays.
    np.testing.assert_allclose(expected, [0.9, 0.81, 0.81, 0.972, 1.1664, 1.1664, 1.1664], rtol=1e-6)


def test_eta_band_custom_factors_and_limits():
    rule = EtaBand(eta_min=5, eta_max=10, decrease=0.5, increase=3.0, min_temperature=0.1, max_temperature=2.0)
    assert float(rule.update(0.15, 100.0)) == pytest.approx(0.1)  # clipped at the floor
    assert float(rule.update(1.0, 1.0)) == pytest.approx(2.0)  # clipped at the ceiling
    assert float(rule.update(1.0, 7.0)) == pytest.approx(1.0)


def test_fixed_temperature():
    assert float(FixedTemperature().update(0.3, 1000.0)) == pytest.approx(0.3)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(eta_min=6, eta_max=5), "eta_min"),
        (dict(eta_min=0.5, eta_max=5), "eta_min must be >= 1"),
        (dict(decrease=1.1), "decrease < 1 < increase"),
        (dict(increase=0.9), "decrease < 1 < increase"),
        (dict(min_temperature=-1.0), "min_temperature"),
    ],
)
def test_eta_band_rejects_impossible_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EtaBand(**kwargs).validate()


def test_temperature_for_eta_hits_the_target_on_hand_made_costs():
    import jax.numpy as jnp

    from biased_mppi.core.temperature import temperature_for_eta

    # Costs 0 and d (K = 2): eta = 1 + exp(-d / lambda), so eta = 1.5 at lambda = d / ln 2, at any scale.
    for d in (1e-3, 1.0, 800.0):
        lam = float(temperature_for_eta(jnp.array([0.0, d]), 1.5, 1e-6, 1e6))
        assert lam == pytest.approx(d / np.log(2.0), rel=1e-4)
    # Infinite costs take no part; a target beyond reach ends at the bracket's end.
    with_inf = jnp.array([0.0, 1.0, jnp.inf])
    assert float(temperature_for_eta(with_inf, 1.5, 1e-6, 1e6)) == pytest.approx(1 / np.log(2), rel=1e-4)
    assert float(temperature_for_eta(jnp.array([0.0, 1.0]), 3.0, 1e-6, 1e6)) == pytest.approx(1e6, rel=1e-4)


def test_auto_start_keeps_lambda_0_where_no_lambda_reaches_the_band():
    import jax.numpy as jnp

    rule = EtaBand(5.0, 10.0, initial="auto")
    assert float(rule.initial_temperature(jnp.float32(0.3), jnp.array([0.0, 1.0, 2.0, jnp.inf]))) == pytest.approx(0.3)
    spread = jnp.linspace(0.0, 100.0, 64)
    lam = float(rule.initial_temperature(jnp.float32(0.3), spread))
    eta = float(jnp.sum(jnp.exp(-spread / lam)))
    assert eta == pytest.approx(np.sqrt(50.0), rel=1e-3)
    with pytest.raises(ValueError, match="EtaBand.initial"):
        EtaBand(initial="costs").validate()


def _first_two_steps(ctrl, x, params=None):
    import jax

    state = ctrl.init(jax.random.key(0))
    _, state, first = ctrl.step(state, x, params)
    _, _, second = ctrl.step(state, x, params)
    return first, second


@pytest.mark.parametrize("problem", ["pendulum", "cartpole", "thrown box"])
def test_auto_start_puts_eta_in_the_band_at_step_1(problem):
    # Three cost scales: the pendulum's (tens), the cart-pole tutorial's (hundreds to thousands) and the
    # thrown box's (distance sums of ~400 plus penalties of 100). lambda_0 alone leaves eta at 1 or K.
    import dataclasses
    import pathlib

    import jax.numpy as jnp

    from biased_mppi.demos import gym_pendulum
    from biased_mppi.paper.scenarios import thrown_box

    if problem == "pendulum":
        ctrl, x, params = gym_pendulum.make_controller("biased", 16, 30), gym_pendulum.X0, None
    elif problem == "cartpole":
        source = (pathlib.Path(__file__).parents[2] / "docs/tutorials/cartpole.py").read_text()
        namespace = {"__name__": "cartpole"}
        exec(compile(source[: source.index("\ncontroller = ")], "cartpole.py", "exec"), namespace)
        from biased_mppi import Controller

        ctrl = Controller(namespace["config"], namespace["dynamics"], namespace["running_cost"])
        x, params = np.array([0.0, 0.0, np.pi, 0.0]), None  # hanging down, as the tutorial starts
    else:
        ctrl = thrown_box.ThrownBoxScenario().controller("biased", 16)
        box = thrown_box.box_state(thrown_box.ThrownBoxScenario().throw(0), 0.0)
        x, params = thrown_box.X0, thrown_box.BoxEstimate(box.position.astype(jnp.float32),
                                                         box.velocity.astype(jnp.float32))
    rule = ctrl.config.temperature_rule
    auto = dataclasses.replace(ctrl, config=dataclasses.replace(
        ctrl.config, temperature_rule=dataclasses.replace(rule, initial="auto")))
    first, second = _first_two_steps(auto, x, params)
    assert rule.eta_min <= first.eta <= rule.eta_max
    assert first.temperature != ctrl.config.temperature  # chosen, not lambda_0
    assert second.temperature == pytest.approx(float(first.temperature))  # in the band: unchanged after
    given, _ = _first_two_steps(ctrl, x, params)
    assert given.temperature == pytest.approx(ctrl.config.temperature)

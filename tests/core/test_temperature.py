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

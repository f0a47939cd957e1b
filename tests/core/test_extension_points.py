"""The core's extension points: temperature rules and weightings as protocols (custom ones plug into
MPPIConfig, incomplete ones are refused at construction), the built-in weightings' names, the classic
weighting's constants computed once, and ``Controller.recording``."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi import Controller, FeedbackPolicy, MPPIConfig, constant
from biased_mppi.core import BiasedWeighting, ClassicWeighting, EtaBand, TemperatureRule, Weighting, coloured
from biased_mppi.core.weighting import ClassicControlCost

DT = 0.1
T, K = 10, 24
X0 = np.array([0.2, -0.1])


def dynamics(x, u, params=None):
    return jnp.stack([x[0] + DT * x[1], x[1] + DT * u[0]])


def cost(x, u, t, params=None):
    return (x[0] - 1.0) ** 2 + 0.1 * x[1] ** 2


def pd(x, t, params):
    return jnp.array([2.0 * (1.0 - x[0]) - 1.5 * x[1]])


def make(ancillary=(), **kw):
    kw = {"horizon": T, "num_samples": K, "state_dim": 2, "control_dim": 1, "noise_cov": 0.5, "lower": -1.0,
          "upper": 1.0, **kw}
    return Controller(MPPIConfig(**kw), dynamics, cost, ancillary=ancillary)


def run(ctrl, steps=3, key=0):
    """(inputs, infos) of ``steps`` eager steps from X0 (the state held fixed: only the plan moves)."""
    state = ctrl.init(jax.random.key(key))
    out = []
    for _ in range(steps):
        u, state, info = ctrl.step(state, X0)
        out.append((u, info))
    return out, state


# ---------------------------------------------------------------------------------------------- temperature
@dataclasses.dataclass(frozen=True)
class Halving:
    """A custom rule: lambda halves after every step, never below ``floor``."""

    floor: float = 1e-3

    def update(self, temperature, eta):
        del eta
        return jnp.maximum(0.5 * temperature, self.floor)

    def validate(self):
        if self.floor <= 0:
            raise ValueError("Halving.floor must be > 0")


def test_a_custom_temperature_rule_drives_lambda():
    ctrl = make(temperature=0.8, temperature_rule=Halving())
    assert isinstance(ctrl.config.temperature_rule, TemperatureRule)
    out, state = run(ctrl, steps=4)
    np.testing.assert_allclose([float(info.temperature) for _, info in out], [0.8, 0.4, 0.2, 0.1], rtol=1e-6)
    assert float(state.temperature) == pytest.approx(0.05)

    def scan(state):
        def body(s, _):
            _, s, info = ctrl.step(s, jnp.asarray(X0, jnp.float32))
            return s, info.temperature
        return jax.lax.scan(body, state, None, length=4)[1]

    np.testing.assert_allclose(jax.jit(scan)(ctrl.init(jax.random.key(0))), [0.8, 0.4, 0.2, 0.1], rtol=1e-6)


def test_a_custom_rule_is_validated_and_its_clip_range_checked():
    with pytest.raises(ValueError, match="Halving.floor"):
        make(temperature_rule=Halving(floor=0.0))

    @dataclasses.dataclass(frozen=True)
    class Clipped(Halving):
        min_temperature: float = 0.2
        max_temperature: float = 1.0

    with pytest.raises(ValueError, match=r"outside the temperature rule's clip range \[0.2, 1.0\]"):
        make(temperature=0.1, temperature_rule=Clipped())
    make(temperature=0.5, temperature_rule=Clipped())


class NoUpdate:
    def validate(self):
        pass


@pytest.mark.parametrize("rule, missing", [(NoUpdate(), r"\['update'\]"), (object(), r"\['update', 'validate'\]"),
                                           ("eta_band", r"\['update', 'validate'\]")])
def test_a_rule_without_the_protocol_methods_is_refused_at_construction(rule, missing):
    with pytest.raises(ValueError, match=rf"temperature_rule .* lacks the TemperatureRule method\(s\) {missing}"):
        MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, temperature_rule=rule)


# ---------------------------------------------------------------------------------------------- weightings
@dataclasses.dataclass(frozen=True)
class SquaredInputs:
    """A custom weighting: S_k + scale * sum_t |v_t|^2, the scale read from the config once."""

    scale: float = 2.0
    name = "squared-inputs"

    def bind(self, config):
        scale = self.scale / float(config.sampling_cov[0, 0])

        def control_cost(plan, samples, temperature):
            del plan, temperature
            return scale * jnp.sum(samples**2, axis=(0, 1))

        return control_cost


def test_a_custom_weighting_sets_the_control_costs_and_the_weights():
    ctrl = make(ancillary=(FeedbackPolicy(pd, "pd"), constant([0.5], "half")), weighting=SquaredInputs(),
                temperature=0.5, record_samples=True)
    cfg = ctrl.config
    assert isinstance(cfg.weighting, Weighting) and cfg.weighting_name == "squared-inputs"
    (_, info), = run(ctrl, steps=1)[0]
    V = np.asarray(info.sampled_controls, np.float64)  # [K, T, 1], the feedback column its true inputs
    expected = 2.0 / 0.5 * np.sum(V**2, axis=(1, 2))
    np.testing.assert_allclose(info.control_costs, expected, rtol=1e-5)
    total = np.asarray(info.costs, np.float64) + expected
    w = np.exp(-(total - total.min()) / 0.5)
    np.testing.assert_allclose(info.weights, w / w.sum(), rtol=1e-3, atol=1e-7)
    np.testing.assert_allclose(info.plan, np.einsum("k,ktm->tm", info.weights, V), atol=1e-5)


@dataclasses.dataclass(frozen=True)
class NoTerm:
    name = "mine"

    def bind(self, config):
        return None


def test_a_weighting_without_a_term_is_the_biased_one_bit_for_bit():
    anc = (FeedbackPolicy(pd, "pd"),)
    ours, _ = run(make(ancillary=anc, weighting=NoTerm()))
    biased, _ = run(make(ancillary=anc))
    for (u1, a), (u2, b) in zip(ours, biased):
        np.testing.assert_array_equal(u1, u2)
        np.testing.assert_array_equal(a.weights, b.weights)
        np.testing.assert_array_equal(a.control_costs, np.zeros(K))


@pytest.mark.parametrize("weighting, missing", [(object(), r"\['name', 'bind'\]"),
                                                (NoUpdate(), r"\['name', 'bind'\]"),
                                                (type("Nameless", (), {"bind": lambda self, c: None})(), r"\['name'\]")])
def test_a_weighting_without_the_protocol_attributes_is_refused(weighting, missing):
    with pytest.raises(ValueError, match=rf"weighting .* lacks the Weighting attribute\(s\) {missing}"):
        MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, weighting=weighting)


@pytest.mark.parametrize("name, kind", [("biased", BiasedWeighting), ("classic", ClassicWeighting)])
def test_a_built_in_weighting_is_its_name(name, kind):
    cfg = MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, weighting=name)
    assert isinstance(cfg.weighting, kind) and cfg.weighting == name and cfg.weighting_name == name
    assert cfg.weighting != ("classic" if name == "biased" else "biased")
    assert hash(cfg.weighting) == hash(name) and cfg.weighting == kind()
    again = dataclasses.replace(cfg, record_samples=True)
    assert again.weighting == name and again.weighting_name == name


def test_the_classic_object_and_the_classic_name_give_the_same_steps():
    kw = dict(ancillary=(FeedbackPolicy(pd, "pd"),), natural_cov=0.3, temperature=0.5)
    by_name, _ = run(make(weighting="classic", **kw))
    by_object, _ = run(make(weighting=ClassicWeighting(), **kw))
    for (u1, a), (u2, b) in zip(by_name, by_object):
        np.testing.assert_array_equal(u1, u2)
        np.testing.assert_array_equal(a.control_costs, b.control_costs)


@pytest.mark.parametrize("kw", [dict(natural_cov=0.3), dict(sampler=coloured(1.0))])
def test_the_classic_constants_are_computed_once_when_the_config_is_built(kw, monkeypatch):
    binds = []

    class Counting(ClassicWeighting):
        def bind(self, config):
            binds.append(config)
            return super().bind(config)

    ctrl = make(weighting=Counting(), temperature=0.5, **kw)
    term = ctrl.config.control_cost
    assert isinstance(term, ClassicControlCost) and binds == [ctrl.config]
    np.testing.assert_allclose(term.natural_precision, np.linalg.inv(ctrl.config.natural_cov_matrix), rtol=1e-6)
    assert term.natural_precision.dtype == np.float32
    if "sampler" in kw:
        assert term.temporal_precision.shape == (1, T, T) and ctrl.config.temporal_precision is term.temporal_precision

    def rebuilt(*args, **kwargs):
        raise AssertionError("a precision or factor was rebuilt after construction")

    for name in ("inv", "cholesky"):
        monkeypatch.setattr(np.linalg, name, rebuilt)
    run(ctrl, steps=2)  # traces and runs the step: no inverse or factorisation in it
    jax.jit(lambda s: ctrl.step(s, jnp.asarray(X0, jnp.float32))[0])(ctrl.init(jax.random.key(1)))
    assert len(binds) == 1


def test_the_biased_weighting_refuses_a_natural_covariance():
    with pytest.raises(ValueError, match="natural_cov only matters"):
        MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, natural_cov=1.0, weighting=BiasedWeighting())


# ---------------------------------------------------------------------------------------------- recording
def test_recording_is_the_same_controller_with_samples_recorded():
    anc = (FeedbackPolicy(pd, "pd"), constant([0.0], "brake"))
    ctrl = make(ancillary=anc, temperature_rule=EtaBand(2, 5))
    recorder = ctrl.recording()
    assert recorder.config.record_samples and not ctrl.config.record_samples
    assert (recorder.dynamics, recorder.running_cost, recorder.terminal_cost, recorder.ancillary) == \
        (ctrl.dynamics, ctrl.running_cost, ctrl.terminal_cost, ctrl.ancillary)
    changed = [f.name for f in dataclasses.fields(MPPIConfig)
               if getattr(recorder.config, f.name) is not getattr(ctrl.config, f.name)]
    assert changed == ["record_samples"]
    assert recorder.recording() is recorder
    plain, s1 = run(ctrl)
    recorded, s2 = run(recorder)
    for (u1, a), (u2, b) in zip(plain, recorded):
        np.testing.assert_array_equal(u1, u2)
        np.testing.assert_array_equal(a.weights, b.weights)
        assert a.sampled_controls is None and b.sampled_controls.shape == (K, T, 1)
        assert b.sampled_states.shape == (K, T + 1, 2)
    np.testing.assert_array_equal(s1.plan, s2.plan)

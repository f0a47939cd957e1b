"""Errors a user meets in the controllers name the function or parameter at fault and say what to do:
user functions' arities (at construction) and output dtypes (when traced, under 64-bit JAX too),
sampler parameters, a two-stage ``discard`` that is not boolean, a noise scale the dtype cannot hold;
and the step info on a fallback is the documented one."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi import Controller, FeedbackPolicy, MPPIConfig, OpenLoop
from biased_mppi.core import AgentFeedbackPolicy, AgentOpenLoop, TwoStageController
from biased_mppi.core.samplers import coloured, halton_spline

DT = 0.1


def dynamics(x, u, params):
    return jnp.stack([x[0] + DT * x[1], x[1] + DT * u[0]])


def cost(x, u, t, params):
    return (x[0] - 1.0) ** 2 + 0.01 * u[0] ** 2


def config(**kw):
    base = dict(horizon=8, num_samples=16, state_dim=2, control_dim=1, noise_cov=0.5, lower=-1.0, upper=1.0)
    return MPPIConfig(**{**base, **kw})


def agent_dynamics(x, u, params):
    return x + DT * u


def agent_cost(x, u, t, agent, params):
    return jnp.sum(x**2)


def two_stage(cfg=None, **kw):
    cfg = cfg or MPPIConfig(horizon=6, num_samples=12, state_dim=4, control_dim=4, noise_cov=0.3, lower=-1.0,
                            upper=1.0)
    return TwoStageController(cfg, 2, kw.pop("agent_dynamics", agent_dynamics), kw.pop("agent_cost", agent_cost),
                              **kw)


@pytest.fixture
def x64():
    """64-bit JAX for one test, switched back off after it."""
    with jax.enable_x64(True):
        yield


# ------------------------------------------------------------------------------ arity (at construction)
@pytest.mark.parametrize("kwargs, match", [
    (dict(dynamics=lambda x, u: x), r"dynamics <lambda>\(x, u\) cannot be called as dynamics\(x, u, params\)"),
    (dict(running_cost=lambda x, u: x[0]),
     r"running_cost <lambda>\(x, u\) cannot be called as running_cost\(x_next, u, t, params\)"),
    (dict(terminal_cost=lambda x, p, q: x[0]), r"terminal_cost .* cannot be called as terminal_cost\(x_T, params\)"),
    (dict(ancillary=(FeedbackPolicy(lambda x, t: x[:1], "pd"),)), r"FeedbackPolicy 'pd': policy\(x, t, params\)"),
    (dict(ancillary=(FeedbackPolicy(lambda x, t, p: x[:1], "pi", init=lambda x0, p: 0.0),)),
     r"FeedbackPolicy 'pi': policy\(x, t, params, state\)"),
    (dict(ancillary=(OpenLoop(lambda x0: x0[:1], "hold"),)), r"OpenLoop 'hold': sequence\(x0, params\)"),
])
def test_a_function_of_the_wrong_arity_is_named_at_construction(kwargs, match):
    fields = {"dynamics": dynamics, "running_cost": cost, **kwargs}
    with pytest.raises(TypeError, match=match):
        Controller(config(), **fields)


def test_defaults_varargs_and_partials_pass_the_arity_check():
    import functools

    def scaled(scale, x, u, t, params):
        return scale * cost(x, u, t, params)

    Controller(config(), lambda x, u, params=None: dynamics(x, u, params), functools.partial(scaled, 2.0),
               terminal_cost=lambda *args: args[0][0] ** 2)
    Controller(config(), jax.jit(dynamics), cost)  # a jitted model keeps its signature
    Controller(config(), dynamics, cost, terminal_cost=jnp.linalg.norm)  # a builtin-like callable


@pytest.mark.parametrize("name, fn, match", [
    ("agent_cost", lambda x, u, t, p: 0.0,
     r"agent_cost .* cannot be called as agent_cost\(x_a, u_a, t, agent, params\)"),
    ("agent_dynamics", lambda x, u: x, r"agent_dynamics\(x_a, u_a, params\)"),
    ("interaction_cost", lambda x, p: 0.0, r"interaction_cost\(x, t, params\)"),
    ("discard", lambda x, u, t, p: False, r"discard\(x_a, u_a, t, agent, params\)"),
    ("agent_terminal_cost", lambda x: 0.0, r"agent_terminal_cost\(x_a, agent, params\)"),
    ("ancillary", (AgentFeedbackPolicy(lambda x, t, p: x, "go"),),
     r"AgentFeedbackPolicy 'go': policy\(x_a, t, agent, params\)"),
    ("ancillary", (AgentOpenLoop(lambda x0, p: x0, "hold"),),
     r"AgentOpenLoop 'hold': sequence\(x_a0, agent, params\)"),
])
def test_a_two_stage_function_of_the_wrong_arity_is_named(name, fn, match):
    with pytest.raises(TypeError, match=match):
        two_stage(**{name: fn})


# ------------------------------------------------------------------------------ output dtypes (when traced)
def float64_offset(x):
    return x + np.array([0.0, 1e-3])  # a NumPy float64 constant: float64 under 64-bit JAX


@pytest.mark.parametrize("fields, match", [
    (dict(dynamics=lambda x, u, p: float64_offset(dynamics(x, u, p))),
     r"dynamics\(x, u, params\) returned float64 where the config's dtype is float32"),
    (dict(running_cost=lambda x, u, t, p: cost(x, u, t, p) + np.float64(1.0)),
     r"running_cost\(x, u, t, params\) returned float64 .*dtype='float64'"),
    (dict(terminal_cost=lambda x, p: jnp.sum(float64_offset(x))), r"terminal_cost\(x, params\) returned float64"),
])
def test_a_float64_output_under_x64_with_a_float32_config_is_named(x64, fields, match):
    ctrl = Controller(config(), **{"dynamics": dynamics, "running_cost": cost, **fields})
    with pytest.raises(ValueError, match=match):
        ctrl.step(ctrl.init(jax.random.key(0)), np.zeros(2))


def test_float32_functions_under_x64_still_run(x64):
    ctrl = Controller(config(), dynamics, lambda x, u, t, p: cost(x, u, t, p) + 1)  # a weak Python constant
    u, state, info = ctrl.step(ctrl.init(jax.random.key(0)), np.zeros(2))
    assert u.dtype == np.float32 and state.plan.dtype == jnp.float32 and np.all(np.isfinite(info.costs))


@pytest.mark.parametrize("name, fn, match", [
    ("agent_cost", lambda x, u, t, a, p: jnp.sum(x**2) + np.float64(0.5),
     r"agent_cost\(x_a, u_a, t, agent, params\) returned float64"),
    ("agent_dynamics", lambda x, u, p: x + DT * u + np.zeros(2),
     r"agent_dynamics\(x_a, u_a, params\) returned float64"),
    ("interaction_cost", lambda x, t, p: jnp.sum(x) * np.float64(2.0),
     r"interaction_cost\(x, t, params\) returned float64"),
])
def test_a_float64_two_stage_output_is_named(x64, name, fn, match):
    ctrl = two_stage(**{name: fn})
    with pytest.raises(ValueError, match=match):
        ctrl.step(ctrl.init(jax.random.key(0)), np.zeros(4))


def test_a_discard_that_is_not_boolean_is_named():
    ctrl = two_stage(discard=lambda x, u, t, a, p: x[0] - 1.0)
    with pytest.raises(ValueError, match=r"discard\(x_a, u_a, t, agent, params\) must return a bool"):
        ctrl.step(ctrl.init(jax.random.key(0)), np.zeros(4))


# ------------------------------------------------------------------------------ parameters
@pytest.mark.parametrize("make, match", [
    (lambda: coloured("pink"), "coloured: beta must be a number"),
    (lambda: coloured(300), r"every beta must be >= 0 and <= 20"),
    (lambda: config(control_dim=2, noise_cov=1.0, lower=None, upper=None, sampler=coloured([0, 1e3])), "beta"),
    (lambda: halton_spline(seed=-1), "halton_spline: seed must be a non-negative integer"),
    (lambda: halton_spline(seed=1.5), "halton_spline: seed"),
    (lambda: two_stage(discard_threshold="high"), "discard_threshold must be a number"),
    (lambda: config(noise_cov=1e300), r"noise_cov \(Sigma_s\) is too large for float32"),
])
def test_a_bad_parameter_is_named_at_construction(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_coloured_validates_its_square_root_when_bound_to_a_horizon():
    from biased_mppi.core.samplers import Coloured

    with pytest.raises(ValueError, match="beta"):
        config(sampler=Coloured((300.0,)))  # built directly, past the factory's check
    config(horizon=200, sampler=coloured(20))  # the largest beta at a long horizon is usable


def test_a_noise_scale_too_large_for_float32_fits_float64(x64):
    config(noise_cov=1e300, dtype="float64")  # what the float32 message suggests
    config(noise_cov=1e20)


# ------------------------------------------------------------------------------ the fallback's info
def test_eta_is_zero_on_a_fallback_whose_weights_were_valid():
    # Finite costs (valid weights) but a plan filter that makes the new plan NaN: the step falls back and
    # eta reads 0, as on a fallback without valid weights.
    class Broken:
        def validate(self, horizon):
            pass

        def apply(self, plan):
            return plan * jnp.nan

    ctrl = Controller(config(plan_filter=Broken()), dynamics, cost)
    _, _, info = ctrl.step(ctrl.init(jax.random.key(0)), np.zeros(2))
    assert np.all(np.isfinite(info.costs))  # the weights themselves were valid
    assert info.fallback and info.eta == 0.0 and np.all(info.weights == 0.0)


def test_two_stage_eta_is_zero_on_a_fallback():
    # Every joint sample infinite (each agent alone is fine, so none is pinned): nothing valid is left.
    ctrl = two_stage(interaction_cost=lambda x, t, p: jnp.inf * jnp.sum(x**2 + 1.0))
    _, _, info = ctrl.step(ctrl.init(jax.random.key(0)), np.zeros(4))
    assert info.fallback and info.eta == 0.0 and not math.isnan(float(info.eta))

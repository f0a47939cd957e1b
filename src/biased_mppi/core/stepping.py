"""What every controller of the core shares around its pure step: the initial state, the checks of an
eager call, the packed eager fast path, and the trace-time checks of a policy's output.

The packed fast path: eagerly, a step returns its info packed in two buffers (floats; ints and bools
as int32), and ``Packing.unpack`` cuts them into NumPy views on the host. Under ``jit``, ``vmap`` or
``scan`` nothing is packed. Why (the dispatch cost per output array): ``docs/core.md``.
"""

from __future__ import annotations

import inspect
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["ControllerState", "SteppingController", "is_tracer", "initial_state", "eager_state", "any_tracer",
           "Packing", "shift_plan", "perturbations", "traced_policy_output", "check_policy_output",
           "check_policy_state", "check_arity", "check_proposal_arity", "check_output_dtype",
           "first_step_temperature"]


class ControllerState(NamedTuple):
    """What carries from one step to the next (a pytree; vmap it for many controllers).

    plan: [T, m] the shifted plan, mean of the next step's Gaussian samples.
    temperature: [] lambda for the next step.
    key: PRNG key of the controller; step t's noise comes from (key, t) (``noise.step_key``), so the key
      itself never changes.
    step: [] int32, number of steps taken.
    """

    plan: jax.Array
    temperature: jax.Array
    key: jax.Array
    step: jax.Array


def is_tracer(x) -> bool:
    """Whether x is being traced (inside jit, vmap, scan, grad)."""
    return isinstance(x, jax.core.Tracer)


def initial_state(config, key, plan=None) -> ControllerState:
    """The initial state of a controller with ``config``: key a PRNG key; plan an optional [T, m] warm
    start (default zeros, clipped into the bounds)."""
    dtype = jnp.dtype(config.dtype)
    lo, hi = config.bounds
    shape = (config.horizon, config.control_dim)
    if plan is None:
        plan = np.clip(np.zeros(shape), lo, hi)
    else:
        if np.shape(plan) != shape:
            raise ValueError(f"plan must have shape (T, m) = {shape}, got {np.shape(plan)}")
        if not is_tracer(plan) and not np.all(np.isfinite(np.asarray(plan))):
            raise ValueError("plan contains NaN or inf")
        plan = jnp.clip(jnp.asarray(plan), lo, hi)
    key = jnp.asarray(key) if not isinstance(key, jax.Array) else key
    return ControllerState(plan=jnp.asarray(plan, dtype), temperature=jnp.asarray(config.temperature, dtype),
                           key=key, step=jnp.zeros((), jnp.int32))


def eager_state(x, state_dim: int, dtype: np.dtype):
    """An eager call's state x in the config's dtype, checked: shape (n,), finite. A NumPy x stays NumPy
    (``jnp.asarray`` would cost ~30 us per call, more than a small step); one dtype for every call, so
    that a float64 NumPy state never compiles a second version."""
    if isinstance(x, jax.Array):
        host = np.asarray(x)
        x = x if x.dtype == dtype else x.astype(dtype)
    else:
        host = x = np.asarray(x, dtype=dtype)
    if host.shape != (state_dim,):
        raise ValueError(f"state x must have shape ({state_dim},) (state_dim={state_dim}), got {host.shape}")
    if not np.isfinite(host).all():
        bad = np.flatnonzero(~np.isfinite(host)).tolist()
        raise ValueError(f"state x has NaN or inf at index {bad}: {host}")
    return x


def any_tracer(state, params) -> bool:
    """Whether a controller state (a flat NamedTuple) or the params hold a tracer."""
    return any(is_tracer(leaf) for leaf in state) or (
        params is not None and any(is_tracer(leaf) for leaf in jax.tree.leaves(params)))


class Packing:
    """The layout of a step info's fields in the two eager buffers.

    info_type: the info NamedTuple; shapes: {field: shape} of the fields present (absent fields are
    None in the info); integer: the fields held as int32 (bools among them listed in ``boolean``).
    """

    def __init__(self, info_type, shapes: dict[str, tuple], integer=(), boolean=()):
        self.info_type = info_type
        self.boolean = tuple(info_type._fields.index(b) for b in boolean)
        offsets = [0, 0]
        self.slices = []  # (field index, buffer, start, stop, shape)
        for name in info_type._fields:
            if name not in shapes:
                continue
            buffer = int(name in integer or name in boolean)
            size = math.prod(shapes[name])
            self.slices.append((info_type._fields.index(name), buffer, offsets[buffer], offsets[buffer] + size,
                                tuple(shapes[name])))
            offsets[buffer] += size

    def pack(self, info) -> tuple[Any, Any]:
        """(floats [F], ints [I] int32) of a traced info."""
        floats, ints = [], []
        for index, buffer, *_ in self.slices:
            value = info[index]
            (ints if buffer else floats).append(jnp.ravel(value).astype(jnp.int32 if buffer else value.dtype))
        return jnp.concatenate(floats), jnp.concatenate(ints)

    def unpack(self, floats, ints):
        """The info, every field a NumPy view of the host buffers (bools compared to 0)."""
        buffers = (np.asarray(floats), np.asarray(ints))
        fields = [None] * len(self.info_type._fields)
        for index, buffer, start, stop, shape in self.slices:
            fields[index] = buffers[buffer][start:stop].reshape(shape)
        for index in self.boolean:
            fields[index] = fields[index] != 0
        return self.info_type(*fields)


def check_policy_output(what: str, u, control_dim: int, what_input: str = "one input") -> None:
    """A policy's traced output u must have shape (m,); a scalar only when m = 1."""
    allowed = ((control_dim,), ()) if control_dim == 1 else ((control_dim,),)
    shape = getattr(u, "shape", None)
    if shape not in allowed:
        scalar = " (a scalar is accepted only when m = 1)" if shape == () else ""
        raise ValueError(f"{what} must return {what_input} of shape ({control_dim},), got "
                         f"{shape if shape is not None else type(u).__name__}{scalar}")


def check_policy_state(what: str, init_state, next_state, signature: str) -> None:
    """A stateful policy must return a state with the structure and shapes of its ``init``'s."""
    same = jax.tree.structure(init_state) == jax.tree.structure(next_state) and all(
        a.shape == b.shape and a.dtype == b.dtype
        for a, b in zip(jax.tree.leaves(init_state), jax.tree.leaves(next_state)))
    if not same:
        raise ValueError(f"{what}: the policy state it returns must have the structure, shapes and dtypes of "
                         f"{signature}: got {next_state}, expected {init_state}")


def check_arity(call: str, fn) -> None:
    """Raise ``TypeError`` naming the function unless ``fn`` accepts the positional arguments of ``call``
    (e.g. ``"running_cost(x_next, u, t, params)"``). Defaults, ``*args`` and partials are read from the
    signature; a callable whose signature cannot be read (some builtins) passes unchecked."""
    try:
        signature = inspect.signature(fn)
    except (TypeError, ValueError):
        return
    arguments = call[call.index("(") + 1: call.rindex(")")].split(", ")
    try:
        signature.bind(*arguments)
    except TypeError as e:
        name = call[: call.index("(")]
        raise TypeError(f"{name} {getattr(fn, '__name__', type(fn).__name__)}{signature} cannot be called as "
                        f"{call} ({e}): it must take these {len(arguments)} positional arguments (ignore the ones it "
                        f"does not use)") from None


def check_proposal_arity(proposal, open_loop: bool, start: str, step: str) -> None:
    """``check_arity`` for an ancillary proposal named ``proposal.name``: an open loop's
    ``sequence(<start>)``, or a feedback policy's ``policy(<step>)`` (``policy(<step>, state)`` and
    ``init(<start>)`` when stateful). start / step: the argument lists, e.g. ``"x0, params"``."""
    what = f"{type(proposal).__name__} {proposal.name!r}: "
    if open_loop:
        check_arity(f"{what}sequence({start})", proposal.sequence)
    elif proposal.stateful:
        check_arity(f"{what}policy({step}, state)", proposal.policy)
        check_arity(f"{what}init({start})", proposal.init)
    else:
        check_arity(f"{what}policy({step})", proposal.policy)


def check_output_dtype(call: str, out, dtype, exact: bool) -> None:
    """Raise ``ValueError`` naming ``call`` when its traced output ``out`` (a ``jax.eval_shape`` result) has a
    floating dtype the controller cannot carry in the config's ``dtype``: ``exact`` (a model's next state)
    needs that dtype itself, otherwise (a cost) any dtype that does not promote it (an int, a float16, a
    weakly typed Python float). The usual cause is a float64 constant under ``jax_enable_x64``."""
    got = jnp.dtype(out.dtype)
    dtype = jnp.dtype(dtype)
    if getattr(out, "weak_type", False) and not exact:
        return
    fits = got == dtype if exact else jnp.promote_types(got, dtype) == dtype
    if fits:
        return
    fix = f"make it return {dtype} (cast its constants or its result to x.dtype)"
    if got in (jnp.float32, jnp.float64):
        fix += f" or set MPPIConfig(dtype='{got}')"
    raise ValueError(f"{call} returned {got} where the config's dtype is {dtype} (a {got} constant or array inside "
                     f"it, e.g. a NumPy float64 under jax_enable_x64?): {fix}")


def first_step_temperature(rule, step, temperature, costs):
    """The lambda [] a step's weights use: ``temperature``, or at step 0 (``step`` int32 []) the rule's
    ``initial_temperature(temperature, costs)`` for a rule whose ``initial`` is ``"auto"``
    (``core.temperature``). costs [K], NaN already +inf. Other rules add nothing to the step."""
    if getattr(rule, "initial", None) != "auto":
        return temperature
    return jax.lax.cond(step == 0, lambda: jnp.asarray(rule.initial_temperature(temperature, costs), temperature.dtype),
                        lambda: temperature)


def shift_plan(config, plan):
    """The plan [T, m] shifted one step, its last input filled as ``config.shift_fill`` says."""
    if config.fill_value is not None:
        last = jnp.asarray(config.fill_value, plan.dtype)
    elif config.shift_fill == "zero":
        lo, hi = config.bounds
        last = jnp.asarray(np.clip(np.zeros(config.control_dim), lo, hi), plan.dtype)
    else:
        last = plan[-1]
    return jnp.concatenate([plan[1:], last[None]], axis=0)


def perturbations(config, z):
    """eps = L z for unit-scale noise z [T, m, N] and Sigma_s = L L' (the square roots of the diagonal
    when Sigma_s is diagonal: no matmul). L is the config's ``noise_factor``, computed once."""
    factor = config.noise_factor
    if factor.ndim == 1:
        return jnp.asarray(factor, z.dtype)[None, :, None] * z
    return jnp.einsum("ij,tjk->tik", jnp.asarray(factor, z.dtype), z)


def traced_policy_output(what: str, policy, init, args: tuple, init_args: tuple, signature: str, init_signature: str):
    """The traced output of a feedback policy called as ``policy(*args)`` (stateless, ``init`` None) or
    ``policy(*args, init(*init_args)) -> (u, state)``, checked for a stateful policy's contract; errors
    raised while tracing the policy get a note naming it. ``signature`` / ``init_signature`` name the
    calls in messages."""
    try:
        if init is None:
            return jax.eval_shape(policy, *args)
        ps = jax.eval_shape(init, *init_args)
        out = jax.eval_shape(policy, *args, ps)
        if not (isinstance(out, tuple) and len(out) == 2):
            raise ValueError(f"{what} is stateful (init given): {signature} must return (u, state), got {out}")
        u, ps_next = out
        check_policy_state(what, ps, ps_next, init_signature)
        return u
    except ValueError:
        raise
    except Exception as e:
        e.add_note(f"(raised while tracing the ancillary {what})")
        raise


class SteppingController:
    """What a controller of the core shares around its pure ``_step(state, x, params) -> (u, next state,
    info)``: ``init``, and a ``step`` that runs the jitted step, packed when called eagerly. A subclass
    calls ``_setup_stepping()`` once its other fields are set, and defines ``_make_packing()``."""

    def _setup_stepping(self) -> None:
        object.__setattr__(self, "_jit_step", jax.jit(self._step))
        object.__setattr__(self, "_packing", self._make_packing())
        object.__setattr__(self, "_np_dtype", np.dtype(self.config.dtype))
        object.__setattr__(self, "_jit_packed", jax.jit(self._step_packed))

    def init(self, key, plan=None) -> ControllerState:
        """The initial state. key: a PRNG key; plan: optional [T, m] warm start (default zeros,
        clipped into the bounds)."""
        return initial_state(self.config, key, plan)

    def step(self, state: ControllerState, x, params=None):
        """One control step. x: [n] the current (joint) state. Returns (u [m], next state, info); eagerly
        the input and the info are NumPy arrays, under jit / vmap / scan JAX arrays."""
        if is_tracer(x):
            return self._jit_step(state, x, params)
        x = eager_state(x, self.config.state_dim, self._np_dtype)
        if any_tracer(state, params):
            return self._jit_step(state, x, params)
        next_state, floats, ints = self._jit_packed(state, x, params)
        info = self._packing.unpack(floats, ints)
        return info.plan[0], next_state, info

    def _step_packed(self, state, x, params):
        _, next_state, info = self._step(state, x, params)
        return (next_state, *self._packing.pack(info))

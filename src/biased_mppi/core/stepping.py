"""What every controller of the core shares around its pure step: the initial state, the checks of an
eager call, the packed eager fast path, the checks of what a user plugs in (a protocol's members,
a function's arity, a policy's traced output). The step itself: ``core.stages``.

The packed fast path: eagerly, a step returns its info packed in two buffers (floats; ints and bools
as int32), and ``Packing.unpack`` cuts them into NumPy views on the host. Under ``jit``, ``vmap`` or
``scan`` nothing is packed. Why (the dispatch cost per output array): ``docs/core.md``.
"""

from __future__ import annotations

import collections.abc
import inspect
import math
import types
import typing
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.core.proposals import FeedbackProposal, OpenLoopProposal, is_open_loop, is_per_agent

__all__ = ["ControllerState", "SteppingController", "is_tracer", "initial_state", "eager_state", "any_tracer",
           "Packing", "shift_plan", "traced_policy_output", "check_policy_output", "check_policy_state",
           "check_arity", "check_proposal_arity", "check_proposals", "check_output_dtype", "check_conforms",
           "protocol_members"]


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
    (``jnp.asarray`` would cost more than a small step, docs/core.md); one dtype for every call, so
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
    elif proposal.init is not None:
        check_arity(f"{what}policy({step}, state)", proposal.policy)
        check_arity(f"{what}init({start})", proposal.init)
    else:
        check_arity(f"{what}policy({step})", proposal.policy)


def check_proposals(proposals, controller: str, per_agent: bool, reserved: tuple[str, ...], start: str,
                    step: str, num_samples: int, room: str) -> tuple[tuple, np.ndarray]:
    """The J ancillary proposals of ``controller`` checked at construction: each an ``OpenLoopProposal``
    or a ``FeedbackProposal`` (``core.proposals``) serving the joint problem (``per_agent`` False) or one
    agent (True), with the arities ``check_proposal_arity`` reads from ``start`` / ``step``; names
    unique and none of ``reserved``; K = ``num_samples`` >= J + 1 (``room`` says what the other
    samples are). Returns (the proposals as a tuple, the feedback ones' indices [Jfb] int32). Raises
    ``TypeError`` for a proposal of the wrong kind or scope, ``ValueError`` for names and K."""
    proposals = tuple(proposals)
    feedback = []
    for i, p in enumerate(proposals):
        open_loop = is_open_loop(p)
        if open_loop and callable(getattr(p, "policy", None)):
            raise TypeError(f"ancillary controller {p!r} has both sequence and policy: a proposal is either open "
                            "loop (sequence) or feedback (policy, init), see biased_mppi.core.proposals")
        check_conforms(p, OpenLoopProposal if open_loop else FeedbackProposal, "ancillary controller",
                       example="or an OpenLoopProposal (name, sequence)" if not open_loop else None, error=TypeError)
        if is_per_agent(p) != per_agent:
            if per_agent:
                raise TypeError(f"ancillary controllers of a {controller} serve one agent (per_agent = True, e.g. "
                                f"AgentFeedbackPolicy or AgentOpenLoop), got the joint {type(p).__name__} {p.name!r}: "
                                "a joint proposal serves the single joint stage, Controller")
            raise TypeError(f"ancillary controllers of a {controller} serve the joint problem (e.g. FeedbackPolicy or "
                            f"OpenLoop), got the per-agent {type(p).__name__} {p.name!r}: per-agent proposals serve "
                            "a TwoStageController")
        check_proposal_arity(p, open_loop, start, step)
        if not open_loop:
            feedback.append(i)
    names = [p.name for p in proposals]
    if len(set(names)) != len(names) or set(reserved) & set(names):
        raise ValueError(f"ancillary names must be unique and not {'/'.join(repr(r) for r in reserved)}: {names}")
    j = len(proposals)
    if num_samples < j + 1:
        raise ValueError(f"num_samples K={num_samples} is too small for {j} ancillary controllers: K must be at least "
                         f"J + 1 = {j + 1} ({room})")
    return proposals, np.asarray(feedback, np.int32)


def protocol_members(protocol) -> list[str]:
    """The members a ``typing.Protocol`` declares (its own and its bases'), in the order written:
    annotated attributes, methods and properties; names starting with ``_`` are left out."""
    members = []
    for cls in reversed(protocol.__mro__):
        if cls in (object, typing.Protocol, typing.Generic) or not getattr(cls, "_is_protocol", False):
            continue
        names = list(cls.__dict__.get("__annotations__", {}))
        names += [k for k, v in cls.__dict__.items() if callable(v) or isinstance(v, property)]
        members += [k for k in names if not k.startswith("_") and k not in members]
    return members


def _fits(value, hint) -> bool:
    """Whether an attribute's value fits its annotation, as far as it can be checked at run time: a
    class, a callable, None, or a union of them (anything else passes)."""
    origin = typing.get_origin(hint)
    if hint is type(None):
        return value is None
    if origin in (typing.Union, types.UnionType):
        return any(_fits(value, arm) for arm in typing.get_args(hint))
    if hint is collections.abc.Callable or origin is collections.abc.Callable:
        return callable(value)
    if isinstance(hint, type) and hint is not typing.Any:
        return isinstance(value, hint)
    return True


def check_conforms(obj, protocol, what: str, example: str | None = None, error: type[Exception] = ValueError) -> None:
    """Raise ``error`` naming ``what`` (e.g. ``"sampler"``), the object and each member of ``protocol``
    it lacks: a method that is missing or not callable, an attribute that is missing or does not fit
    its annotation (a ``str`` name, a callable). The message lists what the protocol needs, then
    ``example`` (e.g. the built-ins to use) and the protocol's module."""
    hints = typing.get_type_hints(protocol)
    missing, methods = [], []
    for name in protocol_members(protocol):
        declared = inspect.getattr_static(protocol, name, None)
        if name in hints and not isinstance(declared, property):
            ok = hasattr(obj, name) and _fits(getattr(obj, name), hints[name])
        elif isinstance(declared, property):
            ok = hasattr(obj, name)
        else:
            methods.append(name)
            ok = callable(getattr(obj, name, None))
        if not ok:
            missing.append(name)
    if not missing:
        return
    needs = [f"{name}({', '.join(list(inspect.signature(getattr(protocol, name)).parameters)[1:])})"
             if name in methods else f"{name}: {_describe(hints.get(name))}" for name in protocol_members(protocol)]
    needs = needs[0] if len(needs) == 1 else ", ".join(needs[:-1]) + " and " + needs[-1]
    kind = "method" if all(name in methods for name in missing) else "attribute"
    example = f"; {example}" if example else ""
    raise error(f"{what} {obj!r} lacks the {protocol.__name__} {kind}(s) {missing}: it needs {needs}{example} "
                f"(see {protocol.__module__})")


def _describe(hint) -> str:
    """An annotation as it reads in a message (``str``, ``Callable``, ``Callable or None``)."""
    if hint is None:
        return "?"
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return " or ".join(_describe(arm) for arm in typing.get_args(hint))
    if hint is type(None):
        return "None"
    if hint is collections.abc.Callable or typing.get_origin(hint) is collections.abc.Callable:
        return "a callable"
    return getattr(hint, "__name__", str(hint))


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
    info)``: ``init``, a ``step`` that runs the jitted step, packed when called eagerly, and J
    (``num_ancillary``, from its ``ancillary`` tuple). A subclass calls ``_setup_stepping()`` once its
    other fields are set, and defines ``_make_packing()``."""

    def _setup_stepping(self) -> None:
        object.__setattr__(self, "_jit_step", jax.jit(self._step))
        object.__setattr__(self, "_packing", self._make_packing())
        object.__setattr__(self, "_np_dtype", np.dtype(self.config.dtype))
        object.__setattr__(self, "_jit_packed", jax.jit(self._step_packed))

    @property
    def num_ancillary(self) -> int:
        """J."""
        return len(self.ancillary)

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

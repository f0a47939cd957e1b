"""Closed loops: a controller driving a plant for a whole episode, as one ``lax.scan``.

The plant may differ from the controller's model (perturbed parameters, a finer integrator); by
default it is the controller's own ``dynamics``. ``run_episode`` jits, vmaps over seeds or
controller states, and never leaves JAX. ``run_in_chunks`` is for episodes that may stop early
(every vessel arrived, a collision): it runs a jitted chunk of steps at a time and checks on the host
after each.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.core.controller import Controller, ControllerState

__all__ = ["Episode", "run_episode", "run_in_chunks"]


class Episode(NamedTuple):
    """One closed-loop run of N steps.

    states: [N + 1, n] plant states, x_0 first.
    controls: [N, m] applied inputs.
    controller_states: ControllerState with a leading [N] axis: the state *before* each step, so
      that ``controller.step(index(controller_states, k), states[k])`` replays step k exactly.
    eta: [N].  temperature: [N] lambda used at each step.  fallback: [N] bool.
    shares: [N, P] each proposal's share of the weight (``controller.source_names``).
    best_cost: [N] lowest sample cost of each step.
    """

    states: jax.Array
    controls: jax.Array
    controller_states: ControllerState
    eta: jax.Array
    temperature: jax.Array
    fallback: jax.Array
    shares: jax.Array
    best_cost: jax.Array


def run_episode(
    controller: Controller,
    state: ControllerState,
    x0,
    num_steps: int,
    params: Any = None,
    plant: Callable | None = None,
    plant_params: Any = None,
) -> Episode:
    """Run ``num_steps`` control steps from x0 [n]; ``plant(x, u, plant_params) -> x_next``."""
    plant = controller.dynamics if plant is None else plant
    plant_params = params if plant_params is None else plant_params
    x0 = jnp.asarray(x0, jnp.dtype(controller.config.dtype))

    def body(carry, _):
        cstate, x = carry
        u, next_cstate, info = controller.step(cstate, x, params)
        x_next = plant(x, u, plant_params).astype(x.dtype)
        out = (x_next, u, cstate, info.eta, info.temperature, info.fallback, info.shares,
               jnp.min(info.costs))
        return (next_cstate, x_next), out

    _, (xs, us, cstates, eta, temp, fallback, shares, best) = jax.lax.scan(
        body, (state, x0), None, length=num_steps
    )
    return Episode(
        states=jnp.concatenate([x0[None], xs], axis=0), controls=us, controller_states=cstates,
        eta=eta, temperature=temp, fallback=fallback, shares=shares, best_cost=best,
    )


def run_in_chunks(chunk: Callable, carry, x0, num_steps: int, chunk_steps: int, finished: Callable, *args):
    """Run ``chunk(carry, *args) -> (carry, outputs)`` (``chunk_steps`` closed-loop steps; outputs a
    tuple whose first entry is the states reached [chunk_steps, n], None entries allowed) until
    ``finished(states [M + 1, n])`` (every state so far, x0 [n] first) is true after a chunk, or
    ``num_steps`` steps have run.

    Returns (states [N + 1, n], outputs with every entry concatenated over the chunks and cut to N
    steps (None stays None; a NamedTuple of outputs comes back as the same NamedTuple)),
    N = min(steps run, num_steps)."""
    parts, states = [], [np.asarray(x0)[None]]
    done = 0
    while done < num_steps:
        carry, out = chunk(carry, *args)
        out = jax.tree.map(np.asarray, out)
        parts.append(out)
        states.append(out[0])
        done += chunk_steps
        if finished(np.concatenate(states)):
            break
    n = min(done, num_steps)
    outputs = [None if parts[0][i] is None else np.concatenate([p[i] for p in parts])[:n]
               for i in range(len(parts[0]))]
    kind = type(parts[0])
    outputs = kind(*outputs) if hasattr(kind, "_fields") else tuple(outputs)  # a NamedTuple stays one
    return np.concatenate(states)[: n + 1], outputs

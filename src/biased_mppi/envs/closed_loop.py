"""A closed loop against a real gymnasium environment: our JAX controller plans with its model, the
env is the plant.

Each step reads the env's *true* state through ``state_of(env)`` (not the observation: Pendulum-v1
observes [cos, sin, theta_dot], our models take [theta, theta_dot]), asks the controller for an
input and sends it to ``env.step``. The loop runs on the host through ``robot.RobotLoop``, as on a
robot: one cycle per env step, the controller state held between them, and the named safe action
(default: zero) sent on a step that falls back. The controller's jitted step is compiled at the
first call and reused by every later step and every later run with the same controller (the eager
path returns NumPy, see ``core.stepping``); the recorded controller states are stacked in NumPy, so
an episode of a new length compiles nothing either.

Conventions: an integer ``seed`` seeds both ``env.reset`` and the controller's key
(``jax.random.key(seed)``). An episode stops after ``num_steps`` steps or when the env terminates or
truncates, whichever comes first (gymnasium's ``TimeLimit``: 200 steps for Pendulum-v1, 999 for
MountainCarContinuous-v0, unless ``gymnasium.make(..., max_episode_steps=...)`` says otherwise).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from biased_mppi.core import ControllerState
from biased_mppi.robot import RobotLoop, SafeAction

__all__ = ["GymEpisode", "run_gym", "check_action_space", "unwrapped_state", "set_unwrapped_state",
           "stack_episodes"]


class GymEpisode(NamedTuple):
    """One closed-loop run of N steps against a gymnasium env (N <= num_steps: fewer if it ended).

    states: [N + 1, n] the env's true states (``state_of``), the one after reset (and ``initial_state``)
      first.
    actions: [N, m] the actions sent to ``env.step`` (in the action space's dtype).
    rewards: [N] the env's rewards.  terminated, truncated: [N] bool, as ``env.step`` returned them.
    controller_states: ControllerState with a leading [N] axis, the state *before* each step:
      ``controller.step(index(controller_states, k), states[k])`` replays step k
      (``controller.recording()`` for its samples).
    eta: [N].  temperature: [N] lambda used at each step.  fallback: [N] bool.
    shares: [N, P] each proposal's share of the weight (``controller.source_names``).
    best_cost: [N] lowest sample cost of each step.
    """

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    controller_states: ControllerState
    eta: np.ndarray
    temperature: np.ndarray
    fallback: np.ndarray
    shares: np.ndarray
    best_cost: np.ndarray

    @property
    def num_steps(self) -> int:
        """N, the steps taken."""
        return int(self.actions.shape[-2])


def unwrapped_state(env) -> np.ndarray:
    """The true state of a classic-control env: ``env.unwrapped.state`` (Pendulum-v1: [theta,
    theta_dot]; MountainCarContinuous-v0: [position, velocity])."""
    state = getattr(env.unwrapped, "state", None)
    if state is None:
        raise ValueError(
            f"{type(env.unwrapped).__name__} has no env.unwrapped.state (the default state_of reads it): pass "
            "run_gym(..., state_of=lambda env: ...) returning the env's true state [n] in the model's coordinates "
            "(and set_state=(env, x) if you give initial_state)")
    return np.asarray(state)


def set_unwrapped_state(env, x) -> None:
    """Put a classic-control env in state x [n] (after ``reset``): ``env.unwrapped.state = x``, in the
    dtype the env keeps it in."""
    if getattr(env.unwrapped, "state", None) is None:
        raise ValueError(
            f"{type(env.unwrapped).__name__} has no env.unwrapped.state to set (the default set_state writes it): "
            "pass run_gym(..., set_state=lambda env, x: ...) that puts the env in state x")
    current = np.asarray(env.unwrapped.state)
    env.unwrapped.state = np.asarray(x, dtype=current.dtype).reshape(current.shape)


def check_action_space(controller, env) -> None:
    """Raise ``ValueError`` unless ``env.action_space`` is a Box of shape (m,) whose bounds contain the
    controller's (an env that clipped the controller's inputs would act differently from the model the
    controller plans with)."""
    space = env.action_space
    m = controller.config.control_dim
    if not isinstance(space, spaces.Box):
        raise ValueError(f"the env's action space is {space}; run_gym needs a continuous Box of shape ({m},)")
    if space.shape != (m,):
        raise ValueError(f"the env's action space has shape {space.shape} but the controller's control_dim is {m}: "
                         f"they must match")
    lo, hi = controller.config.bounds
    low, high = np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)
    for i in range(m):
        if not (low[i] <= lo[i] <= hi[i] <= high[i]):
            raise ValueError(
                f"input {i}: the controller's bounds [{lo[i]:g}, {hi[i]:g}] are not inside the env's action space "
                f"[{low[i]:g}, {high[i]:g}]; the env would clip its inputs and the model would not see it: set "
                f"MPPIConfig(lower=..., upper=...) to the env's bounds (or inside them)")


def _checked_state(state_of, env, n: int) -> np.ndarray:
    x = np.asarray(state_of(env))
    if x.shape != (n,):
        raise ValueError(f"state_of(env) returned shape {x.shape}, but the controller's state_dim is {n}: state_of "
                         f"must return the env's true state [n] (e.g. unwrapped_state: env.unwrapped.state)")
    return x


def run_gym(
    controller,
    env,
    num_steps: int,
    seed: int,
    state_of: Callable[[Any], Any] = unwrapped_state,
    *,
    initial_state=None,
    set_state: Callable[[Any, Any], None] = set_unwrapped_state,
    params: Any = None,
    safe_action: SafeAction | None = None,
) -> GymEpisode:
    """Run ``controller`` (``init(key)``, ``step(state, x, params) -> (u, state, info)``) against the
    gymnasium ``env`` for at most ``num_steps`` steps.

    The env is reset with ``seed`` (the controller's key is ``jax.random.key(seed)``); if
    ``initial_state`` [n] is given, ``set_state(env, initial_state)`` then puts the env in that state
    (default: ``env.unwrapped.state = initial_state``). ``state_of(env) -> x [n]`` reads the true
    state before every step. ``safe_action`` (default ``SafeAction.zero()``) is sent on a step that falls
    back (no valid sample) and on a state the loop refuses (NaN or inf: no step runs; its ``eta`` is 0,
    its ``best_cost`` NaN and its ``fallback`` flag set). Raises ``ValueError`` before any step if the env's action space does not
    match the controller (``check_action_space``), ``state_of`` returns the wrong shape, or ``num_steps`` or
    ``seed`` is not a non-negative integer."""
    for name, value in (("num_steps", num_steps), ("seed", seed)):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f"run_gym: {name} must be a non-negative integer, got {value!r}"
                             + (" (the seed makes the env's reset and the controller's key)" if name == "seed" else ""))
    check_action_space(controller, env)
    n = controller.config.state_dim
    env.reset(seed=int(seed))
    if initial_state is not None:
        set_state(env, initial_state)
    x = _checked_state(state_of, env, n)
    space = env.action_space
    loop = RobotLoop(controller, x, params, key=jax.random.key(int(seed)), safe_action=safe_action, warm_up=False)
    cstate = loop.state
    states, actions, rewards, terminated, truncated = [x], [], [], [], []
    cstates, eta, temperature, fallback, shares, best = [], [], [], [], [], []
    for _ in range(num_steps):
        command = loop.command(x, params)
        info = command.info
        action = np.asarray(command.control, dtype=space.dtype).reshape(space.shape)
        _, reward, term, trunc, _ = env.step(action)
        cstates.append(command.state)
        actions.append(action)
        rewards.append(float(reward))
        terminated.append(bool(term))
        truncated.append(bool(trunc))
        fallback.append(command.source != "plan")
        if info is None:  # no step ran (a state the loop refused): nothing weighted, the temperature kept
            eta.append(0.0)
            temperature.append(float(np.asarray(command.state.temperature)))
            shares.append(np.zeros(len(controller.source_names)))
            best.append(np.nan)
        else:
            eta.append(info.eta)
            temperature.append(info.temperature)
            shares.append(np.asarray(info.shares))
            best.append(np.min(info.costs))
        x = _checked_state(state_of, env, n)
        states.append(x)
        if term or trunc:
            break
    m, num_sources = controller.config.control_dim, len(controller.source_names)
    stacked = _stack_states(cstates, cstate)
    return GymEpisode(
        states=np.stack(states),
        actions=np.asarray(actions, dtype=space.dtype).reshape(len(actions), m),
        rewards=np.asarray(rewards, np.float64),
        terminated=np.asarray(terminated, bool),
        truncated=np.asarray(truncated, bool),
        controller_states=stacked,
        eta=np.asarray(eta, np.float64),
        temperature=np.asarray(temperature, np.float64),
        fallback=np.asarray(fallback, bool),
        shares=np.asarray(shares, np.float64).reshape(len(shares), num_sources),
        best_cost=np.asarray(best, np.float64),
    )


def _stack_host(leaves, like):
    """Leaves of one kind stacked on the host: NumPy arrays, PRNG keys as one key array (``jnp.stack`` of
    N arrays would compile a new program for every episode length N)."""
    if jax.dtypes.issubdtype(like.dtype, jax.dtypes.prng_key):
        data = np.stack([np.asarray(jax.random.key_data(k)) for k in leaves]) if leaves else \
            np.zeros((0, *np.shape(jax.random.key_data(like))), np.uint32)
        return jax.random.wrap_key_data(data, impl=jax.random.key_impl(like))
    return np.stack([np.asarray(a) for a in leaves]) if leaves else np.zeros((0, *np.shape(like)), like.dtype)


def _stack_states(cstates: list, like: ControllerState) -> ControllerState:
    """The controller states of an episode as one ControllerState with a leading [N] axis."""
    return ControllerState(*[_stack_host([s[i] for s in cstates], like[i]) for i in range(len(like))])


def stack_episodes(episodes: Sequence[GymEpisode]) -> GymEpisode:
    """Episodes of the same length N as one GymEpisode whose fields have a leading [S] axis."""
    lengths = sorted({e.num_steps for e in episodes})
    if not episodes or len(lengths) != 1:
        raise ValueError(f"stack_episodes needs one or more episodes of equal length, got lengths {lengths} (an env "
                         f"that terminated or truncated early ends its episode early)")
    fields = [jax.tree.map(lambda *leaves: jnp.stack(leaves), *[e[i] for e in episodes])
              if name == "controller_states" else np.stack([e[i] for e in episodes])
              for i, name in enumerate(GymEpisode._fields)]
    return GymEpisode(*fields)

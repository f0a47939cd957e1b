"""A controller on a robot: ``RobotLoop`` holds the controller state between control cycles, compiles
before the first one, and answers every cycle with a defined input, whatever the state estimate or
the planner did.

One cycle, ``command(x, params, age=None, deadline=None)``:
  * x None (no state known)                                -> the safe action   (source "stale")
  * x not finite or of the wrong shape, params not fitting -> the safe action   (source "invalid")
  * age (seconds since x was measured) > ``max_age``       -> the safe action   (source "stale")
  * otherwise one controller step (compute time measured):
      - it finished after ``deadline`` seconds              -> the previous plan's next input
                                                               (source "overrun", a missed deadline);
        after ``overrun_hold`` overruns in a row, the safe action instead (source "overrun-safe")
      - it fell back (no valid sample, ``info.fallback``)   -> the safe action   (source "fallback")
      - else                                                -> the plan's first input (source "plan")
On every cycle that does not plan (invalid, stale, overrun) the held plan is shifted one step, so it
stays aligned with time. The step of an overrun goes on in its worker thread and its result is
thrown away; until it ends, later cycles are overruns too (a step is never started twice).

The **safe action** (``SafeAction``) is named and evaluated on the host in NumPy, never compiled, so
it cannot fail with the controller: ``SafeAction.zero()`` (the zero input, clipped into the bounds:
braking for a velocity-controlled base) or ``SafeAction(name, policy)`` with ``policy(x, params) ->
u [m]`` (x may be None when no valid state is known). Its output is clipped to the bounds; if it
raises or is not finite, the zero input is used and the cycle says so (``Command.source``).

**Delay compensation** (``delay_compensation=True``, needs ``period``): x measured ``age`` seconds
ago is rolled forward with the controller's own model through the inputs this loop sent in that
time, ``round(age / period)`` whole model steps (the model is discrete), before planning.

Conventions: the controller is any ``Controller`` or ``TwoStageController`` (``init(key)``,
``step(state, x, params) -> (u, state, info)``). ``params`` keeps the structure, shapes and dtypes of
the ``example_params`` the loop was compiled with (leaves are cast to them), so no cycle recompiles.
Times are seconds from ``time.perf_counter``.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import time
from collections import deque
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import numpy as np

from biased_mppi.core.stepping import ControllerState, shift_plan

__all__ = ["RobotLoop", "SafeAction", "Command", "LoopStats", "SOURCES"]

# What a cycle's input came from (``Command.source``).
SOURCES = ("plan", "overrun", "overrun-safe", "fallback", "stale", "invalid")


@dataclasses.dataclass(frozen=True)
class SafeAction:
    """A named input for the cycles that cannot use the plan (module docstring).

    policy: ``policy(x [n] or None, params) -> u [m]``, evaluated in NumPy on the host; None is the zero
    input. ``SafeAction.zero()`` names it "zero"; a braking policy for a mobile base is usually zero
    velocity too, but a name says what the robot does in the logs.
    """

    name: str = "zero"
    policy: Callable[[Any, Any], Any] | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError("a SafeAction needs a non-empty name (it is what the logs and diagnostics show)")
        if self.policy is not None and not callable(self.policy):
            raise TypeError(f"SafeAction {self.name!r}: policy must be callable (x, params) -> u, or None for zero")

    @classmethod
    def zero(cls, name: str = "zero") -> SafeAction:
        """The zero input (clipped into the controller's bounds)."""
        return cls(name=name)

    def evaluate(self, x, params, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, bool]:
        """(u [m] inside the bounds, whether the policy's own output was used)."""
        zero = np.clip(np.zeros_like(lower), lower, upper)
        if self.policy is None:
            return zero, True
        try:
            u = np.asarray(self.policy(x, params), dtype=np.float64).reshape(-1)
        except Exception:  # a safe action must never take the loop down
            return zero, False
        if u.shape != lower.shape or not np.all(np.isfinite(u)):
            return zero, False
        return np.clip(u, lower, upper), True


class Command(NamedTuple):
    """One cycle's answer.

    control: [m] float64, the input to send (always finite, inside the bounds).
    source: which rule chose it (``SOURCES``).
    info: the step's info (NumPy) when a step finished in time, else None.
    compute_s: seconds the step took (NaN when no step finished in this cycle).
    state: the controller state *before* this cycle (``controller.step(state, x)`` replays it).
    x: [n] the state planned on (after delay compensation), None on invalid / stale cycles.
    """

    control: np.ndarray
    source: str
    info: Any
    compute_s: float
    state: ControllerState
    x: np.ndarray | None


@dataclasses.dataclass
class LoopStats:
    """Counters since the last ``reset_stats``. compute_s: the compute time of every finished step (the
    last 100 000)."""

    cycles: int = 0
    planned: int = 0
    missed_deadlines: int = 0
    fallbacks: int = 0
    stale: int = 0
    invalid: int = 0
    safe_actions: int = 0
    compute_s: deque = dataclasses.field(default_factory=lambda: deque(maxlen=100_000))

    def percentile_ms(self, q: float) -> float:
        """The q-th percentile of the compute times [ms] (NaN when none)."""
        return float(np.percentile(self.compute_s, q) * 1e3) if self.compute_s else math.nan


class RobotLoop:
    """A controller driven one cycle at a time by a robot (module docstring).

    Args:
      controller: a ``Controller`` or ``TwoStageController``.
      example_state: [n] a representative state, for the compilation (and the params' structure).
      example_params: the params the cycles will pass (structure, shapes, dtypes are kept).
      key: the controller's PRNG key (default ``jax.random.key(0)``).
      safe_action: what to send when the plan cannot be used (default ``SafeAction.zero()``).
      max_age: seconds after which a state is stale (None: never).
      overrun_hold: consecutive overruns served from the shifted plan before the safe action.
      period: the control period [s] (needed for ``delay_compensation``).
      delay_compensation: roll x forward by its age with the model (module docstring).
      warm_up: compile now (default); False leaves it to ``warm_up()`` or the first cycle.
    """

    def __init__(self, controller: Any, example_state: Any, example_params: Any = None, *, key: jax.Array | None = None,
                 safe_action: SafeAction | None = None, max_age: float | None = None, overrun_hold: int = 3,
                 period: float | None = None, delay_compensation: bool = False, warm_up: bool = True):
        cfg = controller.config
        self.controller = controller
        self.safe_action = SafeAction.zero() if safe_action is None else safe_action
        if not isinstance(self.safe_action, SafeAction):
            raise TypeError("safe_action must be a SafeAction (SafeAction.zero() or SafeAction(name, policy))")
        if max_age is not None and not (max_age > 0):
            raise ValueError(f"max_age must be positive seconds (or None for never stale), got {max_age!r}")
        if isinstance(overrun_hold, bool) or not isinstance(overrun_hold, int) or overrun_hold < 0:
            raise ValueError(f"overrun_hold must be a non-negative integer, got {overrun_hold!r}")
        if period is not None and not (period > 0):
            raise ValueError(f"period must be positive seconds, got {period!r}")
        if delay_compensation and period is None:
            raise ValueError("delay_compensation needs the control period: RobotLoop(..., period=seconds)")
        self.max_age, self.overrun_hold = max_age, overrun_hold
        self.period, self.delay_compensation = period, bool(delay_compensation)
        self._dtype = np.dtype(cfg.dtype)
        self._lower, self._upper = (np.asarray(b, np.float64) for b in cfg.bounds)
        x0 = np.asarray(example_state, self._dtype)
        if x0.shape != (cfg.state_dim,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"example_state must be a finite state of shape ({cfg.state_dim},), got "
                             f"{np.asarray(example_state)!r}")
        self._example_state = x0
        self._params_def = jax.tree.structure(example_params)
        self._params_leaves = [np.asarray(leaf) for leaf in jax.tree.leaves(example_params)]
        self._example_params = self.cast_params(example_params)
        self._key = jax.random.key(0) if key is None else key
        self.state = controller.init(self._key)
        self.stats = LoopStats()
        self.compile_s: float | None = None
        self._overruns_in_row = 0
        self._pending: concurrent.futures.Future | None = None
        self._worker: concurrent.futures.ThreadPoolExecutor | None = None
        self._sent: deque = deque(maxlen=max(1, cfg.horizon))  # the inputs sent, newest last
        self._model = jax.jit(controller.dynamics) if self.delay_compensation else None
        if warm_up:
            self.warm_up()

    # ------------------------------------------------------------------ set-up
    def cast_params(self, params):
        """``params`` in the structure and dtypes of ``example_params`` (ValueError if they differ)."""
        leaves, treedef = jax.tree.flatten(params)
        if treedef != self._params_def:
            raise ValueError(f"params must have the structure of the example params the loop was compiled with "
                             f"({self._params_def}), got {treedef}")
        out = []
        for leaf, ref in zip(leaves, self._params_leaves):
            arr = np.asarray(leaf, dtype=ref.dtype)
            if arr.shape != ref.shape:
                raise ValueError(f"a params leaf has shape {arr.shape}, the example params' {ref.shape}")
            out.append(arr)
        return jax.tree.unflatten(treedef, out)

    def warm_up(self) -> float:
        """Compile the step (and run it once on the example) so no control cycle compiles; returns the
        seconds it took. The controller state is left as it was."""
        t0 = time.perf_counter()
        u, _, info = self.controller.step(self.state, self._example_state, self._example_params)
        np.asarray(u)
        if self._model is not None:
            np.asarray(self._model(self._example_state, np.asarray(u, self._dtype), self._example_params))
        self.compile_s = time.perf_counter() - t0
        return self.compile_s

    def reset(self, key=None, plan=None) -> None:
        """A fresh controller state (a new run): key (default: the loop's), plan an optional warm start
        [T, m]; the counters are reset too. A step still running from an overrun is left to finish."""
        if key is not None:
            self._key = key
        self.state = self.controller.init(self._key, plan)
        self._overruns_in_row = 0
        self._sent.clear()
        self.reset_stats()

    def reset_stats(self) -> None:
        self.stats = LoopStats()

    def close(self) -> None:
        """Stop the worker thread (a running step is abandoned)."""
        if self._worker is not None:
            self._worker.shutdown(wait=False, cancel_futures=True)
            self._worker = None

    @property
    def busy(self) -> bool:
        """A step of an earlier overrun is still running."""
        return self._pending is not None and not self._pending.done()

    # ------------------------------------------------------------------ one cycle
    def safe(self, x, params) -> tuple[np.ndarray, bool]:
        """The safe action at x (None if unknown): (u [m], whether the policy's own output was used)."""
        return self.safe_action.evaluate(x, params, self._lower, self._upper)

    def _finish(self, state, control, source, info=None, compute_s=math.nan, x=None) -> Command:
        control = np.asarray(control, np.float64).reshape(-1)
        self._sent.append(control)
        self.stats.cycles += 1
        if source not in ("plan", "overrun"):
            self.stats.safe_actions += 1
        return Command(control=control, source=source, info=info, compute_s=compute_s, state=state, x=x)

    def _advance(self) -> None:
        """Shift the held plan one step (a cycle that did not plan)."""
        s = self.state
        self.state = ControllerState(plan=shift_plan(self.controller.config, s.plan), temperature=s.temperature,
                                     key=s.key, step=s.step + 1)

    def _checked(self, x) -> np.ndarray | None:
        try:
            arr = np.asarray(x, self._dtype)
        except (TypeError, ValueError):
            return None
        if arr.shape != (self.controller.config.state_dim,) or not np.all(np.isfinite(arr)):
            return None
        return arr

    def _compensate(self, x: np.ndarray, age: float | None, params) -> np.ndarray:
        if not self.delay_compensation or age is None or age <= 0 or not self._sent:
            return x
        steps = min(int(round(age / self.period)), len(self._sent))
        if steps == 0:
            return x
        for u in list(self._sent)[-steps:]:
            x = np.asarray(self._model(x, np.asarray(u, self._dtype), params), self._dtype)
        return x if np.all(np.isfinite(x)) else None

    def command(self, x, params=None, age: float | None = None, deadline: float | None = None) -> Command:
        """The input for this cycle (module docstring). x: [n] the latest state estimate; params: as the
        example params; age: seconds since x was measured (None: fresh); deadline: seconds this cycle
        may take (None: wait for the step however long it takes, in this thread)."""
        before = self.state
        if x is None:  # no state known yet (or any more)
            self.stats.stale += 1
            self._advance()
            return self._finish(before, self.safe(None, params)[0], "stale")
        checked = self._checked(x)
        if checked is not None and (params is not None or self._params_leaves):
            try:
                params = self.cast_params(params)
            except (TypeError, ValueError):
                checked = None  # params that do not fit the compiled step cannot be planned on
        if checked is None:
            self.stats.invalid += 1
            self._advance()
            return self._finish(before, self.safe(None, params)[0], "invalid")
        if self.max_age is not None and age is not None and not (age <= self.max_age):
            self.stats.stale += 1
            self._advance()
            return self._finish(before, self.safe(checked, params)[0], "stale")
        planned_on = self._compensate(checked, age, params)
        if planned_on is None:
            self.stats.invalid += 1
            self._advance()
            return self._finish(before, self.safe(checked, params)[0], "invalid")
        if deadline is None:
            t0 = time.perf_counter()
            u, next_state, info = self.controller.step(before, planned_on, params)
            compute = time.perf_counter() - t0
            return self._planned(before, next_state, u, info, compute, planned_on, params)
        return self._within(before, planned_on, params, deadline)

    def _planned(self, before, next_state, u, info, compute, x, params) -> Command:
        self.stats.compute_s.append(compute)
        self._overruns_in_row = 0
        self.state = next_state
        if bool(info.fallback):
            self.stats.fallbacks += 1
            return self._finish(before, self.safe(x, params)[0], "fallback", info, compute, x)
        self.stats.planned += 1
        return self._finish(before, np.asarray(u), "plan", info, compute, x)

    def _within(self, before, x, params, deadline: float) -> Command:
        if self._worker is None:
            self._worker = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="biased-mppi-step")
        t0 = time.perf_counter()
        if not self.busy:
            def work():
                start = time.perf_counter()
                u, next_state, info = self.controller.step(before, x, params)
                u = np.asarray(u)
                return u, next_state, info, time.perf_counter() - start

            self._pending = self._worker.submit(work)
            try:
                u, next_state, info, compute = self._pending.result(timeout=max(0.0, deadline))
                self._pending = None
                if time.perf_counter() - t0 <= deadline:
                    return self._planned(before, next_state, u, info, compute, x, params)
                self.stats.compute_s.append(compute)  # finished, but too late to be sent
            except concurrent.futures.TimeoutError:
                pass  # the step goes on in the worker; its result is dropped when it ends
        return self._overrun(before, x, params)

    def _overrun(self, before, x, params) -> Command:
        self.stats.missed_deadlines += 1
        self._overruns_in_row += 1
        held = np.asarray(before.plan[0], np.float64)
        self._advance()
        if self._overruns_in_row > self.overrun_hold or not np.all(np.isfinite(held)):
            return self._finish(before, self.safe(x, params)[0], "overrun-safe", x=x)
        return self._finish(before, np.clip(held, self._lower, self._upper), "overrun", x=x)

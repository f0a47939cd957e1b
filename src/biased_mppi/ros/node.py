"""A ROS 2 lifecycle node that runs any ``Controller`` or ``TwoStageController`` on a robot.

Lifecycle (``lifecycle_msgs``; drive it with ``ros2 lifecycle set`` or the node's ``change_state``
service, or start it with ``autostart``):
  configure   read and check the parameters, build the controller and compile it (``RobotLoop``), so
              that the first control cycle is not a compile; subscribe and advertise.
  activate    a fresh controller state (key from the ``seed`` parameter), then a timer at ``rate_hz``.
  deactivate  stop the timer, publish the safe action, publish the run's loop summary.
  cleanup     drop the controller, the subscriptions and the publishers.

One control cycle (the timer): the latest state reading (``ControllerSpec.state``) and the latest
reading of every other input (``ControllerSpec.inputs``, turned into the controller's params by
``params_of``) go to ``RobotLoop.command`` with the deadline ``deadline_fraction / rate_hz``:
  * no state yet, or the newest reading (state or input) older than ``stale_periods`` periods: the
    safe action, and a warning (at most one a second);
  * the step not done by the deadline: the previous plan's next input, a missed deadline counted;
  * the step fell back (no valid sample): the safe action.
A message the adapter cannot read (a field missing, a wrong length, NaN or inf) is dropped and counted:
it is never planned on, and the previous reading ages until it is stale.

Parameters (``PARAMETERS``) are checked when set: a value the controller cannot take (K below J + 1,
eta_min > eta_max, an unknown sampler, ...) is refused with the reason, and the node keeps running
with its previous configuration. A good value for the controller (num_samples, horizon, eta band,
temperature, sampler, markers) is compiled in the background while the old controller keeps control,
and takes over at the next cycle.

Topics (names relative to the node's namespace; ``~`` is the node's name):
  in   ``state_topic`` (the state adapter's type), each input's topic
  out  ``command_topic`` (the command adapter's type); ``~/diagnostics`` diagnostic_msgs/DiagnosticArray
       (compute time, eta, lambda, each proposal's share, fallback, misses, dropped messages, latency);
       ``~/plan`` nav_msgs/Path (the new plan rolled out); ``~/samples``
       visualization_msgs/MarkerArray (the ``markers`` lowest-cost samples, green = cheapest, red =
       costliest shown: the paper's Fig. 8 in rviz); ``~/loop_summary`` std_msgs/String, JSON, after
       every deactivation (transient local): the run's counters and latency percentiles.
Latency: from the stamp of the state message planned on to the command's publication [ms].
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

import jax
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from biased_mppi.core import EtaBand, FixedTemperature
from biased_mppi.core.presets import SAMPLING_PRESETS, sampling_preset
from biased_mppi.robot import LoopStats, RobotLoop, SafeAction
from biased_mppi.ros.adapters import CommandAdapter, Reading, StateAdapter, quaternion_of_yaw

__all__ = ["ControllerNode", "ControllerSpec", "Input", "NodeSettings", "PARAMETERS", "reconfigured", "run_node", "serve",
           "make_executor", "EXECUTORS"]

_NOT_READY = object()


@dataclasses.dataclass(frozen=True)
class Input:
    """A further subscription: its latest reading is ``readings[name]`` for ``ControllerSpec.params_of``."""

    name: str
    topic: str
    adapter: StateAdapter


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """What a node plans for and how it is wired.

    controller: the controller at its default settings (the parameters' defaults are read from it).
    state: the state adapter; command: the command adapter.
    example_state: [n] a representative state (compilation); example_params: the params the cycles pass.
    inputs: further subscriptions; params_of(readings {name: Reading}) -> params, or None while an input
      has no reading yet (the cycle then sends the safe action). Default: params = None.
    safe_action: ``robot.SafeAction`` (default zero).
    pose_of: x [n] -> (x, y, yaw) of a state, to draw the plan and the samples (default: x[0], x[1],
      x[2] if n > 2 else 0).
    """

    controller: Any
    state: StateAdapter
    command: CommandAdapter
    example_state: Any
    example_params: Any = None
    inputs: tuple[Input, ...] = ()
    params_of: Callable[[Mapping[str, Reading]], Any] | None = None
    safe_action: SafeAction = SafeAction.zero()
    state_topic: str = "state"
    command_topic: str = "cmd_vel"
    frame_id: str = "map"
    pose_of: Callable[[np.ndarray], tuple[float, float, float]] | None = None


def _parameter(default, description: str, *, controller: bool = False):
    """A node parameter: its default, its description, and whether a new value rebuilds the controller."""
    return dataclasses.field(default=default, metadata={"description": description, "controller": controller})


@dataclasses.dataclass(frozen=True)
class NodeSettings:
    """The node's parameters, checked (``check``); the controller's own defaults fill in num_samples ..
    temperature (``of``)."""

    rate_hz: float = _parameter(10.0, "control rate [Hz]; the deadline of a cycle is deadline_fraction / rate_hz")
    num_samples: int = _parameter(100, "K, samples per step (at least the ancillary count + 1)", controller=True)
    horizon: int = _parameter(30, "T, inputs per plan", controller=True)
    eta_min: float = _parameter(0.0, "lower end of the eta band (0 with eta_max 0: a fixed temperature)",
                                controller=True)
    eta_max: float = _parameter(0.0, "upper end of the eta band", controller=True)
    temperature: float = _parameter(0.1, "the initial lambda (> 0)", controller=True)
    sampler: str = _parameter("", f"a sampling preset: {', '.join(SAMPLING_PRESETS)} ('' keeps the controller's "
                                  "own)", controller=True)
    markers: int = _parameter(20, "lowest-cost samples drawn on ~/samples (0: none, and no sample recording)",
                              controller=True)
    seed: int = _parameter(0, "the controller's PRNG seed, applied at every activation")
    stale_periods: int = _parameter(3, "a reading older than this many periods gives the safe action")
    deadline_fraction: float = _parameter(0.9, "fraction of the period a step may take before its cycle is a "
                                               "miss (0, 1]")
    overrun_hold: int = _parameter(3, "missed deadlines in a row served from the shifted plan before the safe "
                                      "action")
    delay_compensation: bool = _parameter(False, "roll the state forward by its age with the model before "
                                                 "planning")

    @classmethod
    def of(cls, controller, **overrides) -> NodeSettings:
        """The defaults read from ``controller``'s config, then ``overrides``."""
        cfg = controller.config
        rule = cfg.temperature_rule
        band = (rule.eta_min, rule.eta_max) if isinstance(rule, EtaBand) else (0.0, 0.0)
        base = dict(num_samples=cfg.num_samples, horizon=cfg.horizon, eta_min=float(band[0]), eta_max=float(band[1]),
                    temperature=float(cfg.temperature))
        return cls(**{**base, **overrides})

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def check(self) -> None:
        """ValueError naming the parameter and what to set, for a value no controller can take."""
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive number of Hz, got {self.rate_hz}")
        if not (0 < self.deadline_fraction <= 1):
            raise ValueError(f"deadline_fraction must be in (0, 1], got {self.deadline_fraction}")
        for name in ("stale_periods",):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        for name in ("overrun_hold", "markers", "seed"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.num_samples < 1 or self.horizon < 1:
            raise ValueError(f"num_samples and horizon must be positive, got {self.num_samples} and {self.horizon}")
        if self.sampler and self.sampler not in SAMPLING_PRESETS:
            raise ValueError(f"unknown sampler {self.sampler!r}; choose from {list(SAMPLING_PRESETS)} ('' keeps the "
                             f"controller's own)")
        if (self.eta_min, self.eta_max) != (0.0, 0.0):
            EtaBand(self.eta_min, self.eta_max).validate()


_TYPES = {"float": float, "int": int, "str": str, "bool": bool}
# name: (type, description), in declaration order: what the node declares and ``biased-mppi ros`` accepts
PARAMETERS = {f.name: (_TYPES[f.type], f.metadata["description"]) for f in dataclasses.fields(NodeSettings)}
_CONTROLLER_KEYS = tuple(f.name for f in dataclasses.fields(NodeSettings) if f.metadata["controller"])


def reconfigured(controller, settings: NodeSettings):
    """``controller`` with the settings' K, T, eta band, temperature, sampler and sample recording (a new
    instance, validated by its own checks: ValueError with their message)."""
    cfg = controller.config
    rule = (FixedTemperature() if (settings.eta_min, settings.eta_max) == (0.0, 0.0)
            else dataclasses.replace(cfg.temperature_rule, eta_min=settings.eta_min, eta_max=settings.eta_max)
            if isinstance(cfg.temperature_rule, EtaBand) else EtaBand(settings.eta_min, settings.eta_max))
    changes = dict(num_samples=settings.num_samples, horizon=settings.horizon, temperature=settings.temperature,
                   temperature_rule=rule, record_samples=settings.markers > 0 or cfg.record_samples, plan_states=True)
    if settings.sampler:
        sampler, plan_filter = sampling_preset(settings.sampler)
        changes.update(sampler=sampler, plan_filter=plan_filter)
    new_cfg = dataclasses.replace(cfg, **changes)
    if new_cfg == cfg:
        return controller
    return dataclasses.replace(controller, config=new_cfg)


def _percentile(values, q) -> float:
    return float(np.percentile(np.asarray(values), q)) if len(values) else math.nan


def _cost_colour(rank: float) -> ColorRGBA:
    """Green (cheapest) to red (costliest shown)."""
    return ColorRGBA(r=float(rank), g=float(1.0 - rank), b=0.1, a=0.8)


class ControllerNode(LifecycleNode):
    """The lifecycle node of the module docstring, for one ``ControllerSpec``."""

    def __init__(self, spec: ControllerSpec, node_name: str = "biased_mppi_controller", **kwargs):
        super().__init__(node_name, **kwargs)
        self.spec = spec
        defaults = NodeSettings.of(spec.controller)
        for name, (kind, description) in PARAMETERS.items():
            self.declare_parameter(name, kind(getattr(defaults, name)), ParameterDescriptor(description=description))
        self.settings = self._read_settings({})
        self.settings.check()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.loop: RobotLoop | None = None
        self._timer = None
        self._subs, self._pubs = [], {}
        self._latest: Reading | None = None
        self._inputs: dict[str, Reading] = {}
        self.dropped = 0
        self._latency_ms: deque = deque(maxlen=100_000)
        self._swap: RobotLoop | None = None
        self._built: NodeSettings | None = None  # the settings of the controller in control or compiling
        self._compiling: threading.Thread | None = None
        self._activations = 0
        self._lock = threading.Lock()
        # The cycle, the inputs and the services (parameters, lifecycle) each in a group of their own, spun by
        # a multi-threaded executor (``serve``): a parameter check or a burst of messages never delays a cycle.
        self._cycle_group, self._input_group = MutuallyExclusiveCallbackGroup(), MutuallyExclusiveCallbackGroup()
        self._cycle_lock = threading.Lock()  # a transition waits for the cycle in flight

    # ------------------------------------------------------------------ parameters
    def _read_settings(self, overrides: dict) -> NodeSettings:
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        values.update(overrides)
        try:
            values = {name: PARAMETERS[name][0](value) for name, value in values.items()}
        except (TypeError, ValueError) as e:
            raise ValueError(f"a parameter has the wrong type: {e}") from None
        return NodeSettings(**values)

    def _candidate(self, settings: NodeSettings):
        """The controller these settings give (ValueError from the settings' or the controller's own checks).
        Cheap: nothing is traced here, so a parameter check never holds a cycle up; a trace-time error shows
        when it compiles (``_compile_in_background`` then restores the previous values)."""
        settings.check()
        return reconfigured(self.spec.controller, settings)

    def _on_set_parameters(self, params) -> SetParametersResult:
        overrides = {p.name: p.value for p in params if p.name in PARAMETERS}
        if not overrides:
            return SetParametersResult(successful=True)
        try:
            settings = self._read_settings(overrides)
            settings.check()
            built = self._built or self.settings  # what the controller in control (or compiling) was built with
            rebuild = any(getattr(settings, k) != getattr(built, k) for k in _CONTROLLER_KEYS)
            ctrl = self._candidate(settings) if rebuild else None
        except ValueError as e:
            self.get_logger().error(f"parameters {sorted(overrides)} refused: {e}")
            return SetParametersResult(successful=False, reason=str(e))
        previous, self.settings = self.settings, settings
        if self.loop is not None:
            if ctrl is not None:
                self._built = settings
                self._compile_in_background(ctrl, settings, previous)
            else:
                self._apply_loop_settings(self.loop)
            if settings.rate_hz != previous.rate_hz and self._timer is not None:
                self._restart_timer()
        return SetParametersResult(successful=True)

    def _compile_in_background(self, ctrl, settings, previous: NodeSettings):
        def work():
            try:
                new = self._new_loop(ctrl, settings)
            except Exception as e:  # the old controller keeps control, and the parameters say so again
                self.get_logger().error(f"the new controller did not compile, keeping the previous one: {e}")
                from rclpy.parameter import Parameter

                changed = [k for k in _CONTROLLER_KEYS if getattr(previous, k) != getattr(settings, k)]
                self._built = previous
                self.set_parameters([Parameter(k, value=getattr(previous, k)) for k in changed])
                return
            with self._lock:
                self._swap = new

        self._compiling = threading.Thread(target=work, name="biased-mppi-compile", daemon=True)
        self._compiling.start()

    def _apply_loop_settings(self, loop: RobotLoop) -> None:
        s = self.settings
        loop.max_age = s.stale_periods * s.period
        loop.overrun_hold = s.overrun_hold
        loop.period = s.period
        loop.delay_compensation = s.delay_compensation  # every loop is built with its model compiled (_new_loop)

    def _new_loop(self, ctrl, settings: NodeSettings) -> RobotLoop:
        loop = RobotLoop(ctrl, self.spec.example_state, self.spec.example_params,
                         key=jax.random.key(settings.seed), safe_action=self.spec.safe_action,
                         max_age=settings.stale_periods * settings.period, overrun_hold=settings.overrun_hold,
                         period=settings.period, delay_compensation=True, warm_up=True)
        loop.delay_compensation = settings.delay_compensation  # compiled either way: switchable at run time
        return loop

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state) -> TransitionCallbackReturn:
        try:
            ctrl = self._candidate(self.settings)
            self.loop = self._new_loop(ctrl, self.settings)
            self._built = self.settings
        except Exception as e:
            self.get_logger().error(f"configure failed: {e}")
            self.loop = None
            return TransitionCallbackReturn.FAILURE
        spec = self.spec
        self._pubs = {
            "command": self.create_publisher(spec.command.msg_type, spec.command_topic, 10),
            "diagnostics": self.create_publisher(DiagnosticArray, "~/diagnostics", 10),
            "plan": self.create_publisher(Path, "~/plan", 1),
            "samples": self.create_publisher(MarkerArray, "~/samples", 1),
            "summary": self.create_publisher(String, "~/loop_summary", QoSProfile(
                depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)),
        }
        self._subs = [self.create_subscription(spec.state.msg_type, spec.state_topic, self._on_state, 5,
                                               callback_group=self._input_group)]
        for item in spec.inputs:
            self._subs.append(self.create_subscription(
                item.adapter.msg_type, item.topic, lambda msg, item=item: self._on_input(item, msg), 5,
                callback_group=self._input_group))
        self.get_logger().info(
            f"configured: K = {ctrl.config.num_samples}, T = {ctrl.config.horizon}, {self.settings.rate_hz:g} Hz, "
            f"compiled in {self.loop.compile_s:.2f} s")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        self._adopt_swap()
        self.loop.reset(jax.random.key(self.settings.seed))
        self.dropped = 0
        self._latency_ms.clear()
        self._activations += 1
        self._restart_timer()
        self.get_logger().info(f"active at {self.settings.rate_hz:g} Hz (seed {self.settings.seed})")
        return super().on_activate(state)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        with self._cycle_lock:
            self._stop_timer()
            self._publish_safe()
        self._pubs["summary"].publish(String(data=json.dumps(self.summary())))
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        with self._cycle_lock:
            self._stop_timer()
        for sub in self._subs:
            self.destroy_subscription(sub)
        for pub in self._pubs.values():
            self.destroy_publisher(pub)
        self._subs, self._pubs = [], {}
        if self.loop is not None:
            self.loop.close()
        self.loop = None
        self._latest, self._inputs = None, {}
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        with self._cycle_lock:
            if self._timer is not None:
                self._stop_timer()
                self._publish_safe()
        return TransitionCallbackReturn.SUCCESS

    def _restart_timer(self):
        self._stop_timer()
        self._timer = self.create_timer(self.settings.period, self._tick, callback_group=self._cycle_group)

    def _stop_timer(self):
        if self._timer is not None:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = None

    def _adopt_swap(self) -> None:
        with self._lock:
            new, self._swap = self._swap, None
        if new is None:
            return
        old = self.loop
        if old.state.plan.shape == new.state.plan.shape:
            new.state = new.state._replace(plan=old.state.plan, step=old.state.step)
        new.stats = old.stats
        self._apply_loop_settings(new)
        old.close()
        self.loop = new
        cfg = new.controller.config
        self.get_logger().info(f"now planning with K = {cfg.num_samples}, T = {cfg.horizon} (compiled in "
                               f"{new.compile_s:.2f} s while the previous controller kept control)")

    # ------------------------------------------------------------------ inputs
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_state(self, msg) -> None:
        reading = self.spec.state(msg, self._now())
        if reading is None:
            self.dropped += 1
            self.get_logger().warning("a state message could not be read (malformed, NaN or inf): dropped",
                                      throttle_duration_sec=1.0)
            return
        self._latest = reading

    def _on_input(self, item: Input, msg) -> None:
        reading = item.adapter(msg, self._now())
        if reading is None:
            self.dropped += 1
            self.get_logger().warning(f"a message on {item.topic} could not be read: dropped", throttle_duration_sec=1.0)
            return
        self._inputs[item.name] = reading

    def _params(self):
        if self.spec.params_of is None:
            return None
        if any(item.name not in self._inputs for item in self.spec.inputs):
            return _NOT_READY
        try:
            params = self.spec.params_of(dict(self._inputs))
        except Exception as e:
            self.get_logger().warning(f"params_of failed: {e}", throttle_duration_sec=1.0)
            return _NOT_READY
        return _NOT_READY if params is None else params

    # ------------------------------------------------------------------ one cycle
    def _tick(self) -> None:
        with self._cycle_lock:
            if self._timer is not None and self.loop is not None:
                self._cycle()

    def _cycle(self) -> None:
        self._adopt_swap()
        loop, settings = self.loop, self.settings
        now = self._now()
        reading, params = self._latest, self._params()
        x = age = None
        if reading is not None and params is not _NOT_READY:
            x = reading.x
            age = now - min([reading.stamp, *(r.stamp for r in self._inputs.values())])
        cmd = loop.command(x, None if params is _NOT_READY else params, age=age,
                           deadline=settings.deadline_fraction * settings.period)
        self._pubs["command"].publish(self.spec.command.write(cmd.control))
        latency = math.nan
        if reading is not None:
            latency = (self._now() - reading.stamp) * 1e3
            if cmd.source in ("plan", "fallback", "overrun", "overrun-safe"):
                self._latency_ms.append(latency)
        if cmd.source == "stale":
            why = "no state received yet" if reading is None else (
                "an input has no reading yet" if params is _NOT_READY else f"the newest reading is {age:.2f} s old")
            self.get_logger().warning(f"stale state ({why}): sending the safe action {loop.safe_action.name!r}",
                                      throttle_duration_sec=1.0)
        elif cmd.source == "fallback":
            self.get_logger().warning("no valid sample: sending the safe action", throttle_duration_sec=1.0)
        self._publish_diagnostics(cmd, latency, math.nan if age is None else age)
        if cmd.info is not None:
            self._publish_plan(cmd)

    def _publish_safe(self) -> None:
        if self.loop is None or "command" not in self._pubs:
            return
        x = None if self._latest is None else self._latest.x
        params = self._params()
        u, _ = self.loop.safe(x, None if params is _NOT_READY else params)
        self._pubs["command"].publish(self.spec.command.write(u))

    def summary(self) -> dict:
        """The counters and percentiles since the last activation (what ``~/loop_summary`` carries)."""
        stats = self.loop.stats if self.loop is not None else LoopStats()
        return {
            "activation": self._activations, "seed": self.settings.seed, "rate_hz": self.settings.rate_hz,
            "num_samples": None if self.loop is None else self.loop.controller.config.num_samples,
            "cycles": stats.cycles, "planned": stats.planned, "missed_deadlines": stats.missed_deadlines,
            "fallbacks": stats.fallbacks, "stale_cycles": stats.stale, "invalid_cycles": stats.invalid,
            "safe_actions": stats.safe_actions, "dropped_messages": self.dropped,
            "latency_p50_ms": _percentile(self._latency_ms, 50), "latency_p99_ms": _percentile(self._latency_ms, 99),
            "latency_max_ms": _percentile(self._latency_ms, 100),
            "compute_p50_ms": stats.percentile_ms(50), "compute_p99_ms": stats.percentile_ms(99),
            "compute_mean_ms": float(np.mean(stats.compute_s) * 1e3) if stats.compute_s else math.nan,
            "compile_s": None if self.loop is None else self.loop.compile_s,
        }

    def _publish_diagnostics(self, cmd, latency: float, state_age: float) -> None:
        stats = self.loop.stats
        info = cmd.info
        values = {"source": cmd.source, "safe_action": self.loop.safe_action.name,
                  "compute_ms": f"{cmd.compute_s * 1e3:.3f}", "latency_ms": f"{latency:.3f}",
                  "state_age_ms": f"{state_age * 1e3:.3f}",  # the oldest reading planned on (state or input)
                  "missed_deadlines": str(stats.missed_deadlines), "dropped_messages": str(self.dropped),
                  "fallbacks": str(stats.fallbacks), "stale_cycles": str(stats.stale),
                  "invalid_cycles": str(stats.invalid), "cycles": str(stats.cycles),
                  "num_samples": str(self.loop.controller.config.num_samples),
                  "horizon": str(self.loop.controller.config.horizon),
                  "latency_p99_ms": f"{_percentile(self._latency_ms, 99):.3f}"}
        if info is not None:
            values.update(eta=f"{float(info.eta):.4g}", temperature=f"{float(info.temperature):.4g}",
                          fallback=str(bool(info.fallback)))
            for name, share in zip(self.loop.controller.source_names, np.asarray(info.shares)):
                values[f"share/{name}"] = f"{float(share):.4f}"
        level = DiagnosticStatus.OK if cmd.source == "plan" else DiagnosticStatus.WARN
        status = DiagnosticStatus(level=level, name=f"biased_mppi: {self.get_name()}", message=cmd.source,
                                  hardware_id=self.get_fully_qualified_name(),
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._pubs["diagnostics"].publish(msg)

    def _pose(self, x, stamp, yaw=None) -> PoseStamped:
        px, py, heading = self._pose_of(x)
        msg = PoseStamped()
        msg.header.stamp, msg.header.frame_id = stamp, self.spec.frame_id
        msg.pose.position.x, msg.pose.position.y = float(px), float(py)
        qx, qy, qz, qw = quaternion_of_yaw(float(heading if yaw is None else yaw))
        msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = qx, qy, qz, qw
        return msg

    def _pose_of(self, x):
        if self.spec.pose_of is not None:
            return self.spec.pose_of(x)
        return float(x[0]), float(x[1]) if len(x) > 1 else 0.0, float(x[2]) if len(x) > 2 else 0.0

    def _publish_plan(self, cmd) -> None:
        info = cmd.info
        stamp = self.get_clock().now().to_msg()
        if info.planned_states is not None and self._pubs["plan"].get_subscription_count():
            path = Path()
            path.header.stamp, path.header.frame_id = stamp, self.spec.frame_id
            path.poses = [self._pose(x, stamp) for x in np.asarray(info.planned_states)]
            self._pubs["plan"].publish(path)
        shown = self.settings.markers
        if shown and info.sampled_states is not None and self._pubs["samples"].get_subscription_count():
            costs = np.asarray(info.costs)
            order = np.argsort(costs)[:shown]
            finite = costs[order][np.isfinite(costs[order])]
            lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
            markers = MarkerArray()
            for i, k in enumerate(order):
                m = Marker()
                m.header.stamp, m.header.frame_id = stamp, self.spec.frame_id
                m.ns, m.id, m.type, m.action = "samples", i, Marker.LINE_STRIP, Marker.ADD
                m.scale.x = 0.02
                m.pose.orientation.w = 1.0
                rank = 1.0 if not np.isfinite(costs[k]) else (costs[k] - lo) / max(hi - lo, 1e-12)
                m.color = _cost_colour(rank)
                m.points = [Point(x=p[0], y=p[1], z=0.0) for p in
                            (self._pose_of(x)[:2] for x in np.asarray(info.sampled_states[k]))]
                m.lifetime.nanosec = int(2e9 / self.settings.rate_hz) % 1_000_000_000
                markers.markers.append(m)
            self._pubs["samples"].publish(markers)


EXECUTORS = ("events", "single", "multi")


def make_executor(kind: str | None = None):
    """The executor a node process spins: ``kind`` or ``$BIASED_MPPI_ROS_EXECUTOR``, default "events" (rclpy's
    EventsExecutor); "single" (SingleThreadedExecutor) or "multi" (MultiThreadedExecutor, 3 threads, the
    node's callback groups then run side by side). Measured with the thrown-box node and simulator at 10 and
    100 Hz (docs/robot.md): events 18 % and 14 % of a core, single 37 % and 23 %, multi 46 % and 28 %."""
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

    kind = kind or os.environ.get("BIASED_MPPI_ROS_EXECUTOR", "events")
    if kind not in EXECUTORS:
        raise ValueError(f"unknown executor {kind!r}; choose from {list(EXECUTORS)}")
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor() if kind == "single" else MultiThreadedExecutor(num_threads=3)


def serve(make_node: Callable[[], Any], on_stop: Callable[[Any], None] | None = None, args=None,
          autostart: Callable[[Any], None] | None = None) -> None:
    """Initialise rclpy, build the node, spin it until SIGINT or SIGTERM, then ``on_stop(node)`` while the
    context is still up (so a last message, the safe action, still goes out), and shut down. rclpy's own
    signal handlers are off: they would shut the context down before ``on_stop``."""
    import signal

    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = make_node()
    executor = make_executor()
    executor.add_node(node)
    try:
        if autostart is not None:
            autostart(node)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    finally:
        if on_stop is not None:
            on_stop(node)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()


def run_node(spec: ControllerSpec, node_name: str = "biased_mppi_controller", autostart: bool = False,
             parameters: Mapping[str, Any] | None = None, args=None) -> None:
    """Run a ``ControllerNode`` until SIGINT / SIGTERM (then it sends the safe action if it was active):
    ``parameters`` override the defaults; ``autostart`` configures and activates it at once (else it
    waits for lifecycle commands)."""
    from rclpy.parameter import Parameter

    def make():
        overrides = [Parameter(k, value=v) for k, v in (parameters or {}).items()]
        return ControllerNode(spec, node_name, parameter_overrides=overrides)

    def start(node):
        node.trigger_configure()
        node.trigger_activate()

    def stop(node):
        with node._cycle_lock:
            if node._timer is not None:  # leave the robot with the safe action
                node._stop_timer()
                node._publish_safe()
                time.sleep(0.05)
        if node.loop is not None:
            node.loop.close()

    serve(make, stop, args=args, autostart=start if autostart else None)

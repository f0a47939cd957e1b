"""Starting ROS 2 processes and talking to them: what the thrown-box campaign and the tests share.

  ``ros_environment(domain_id)``  the environment of every process: its ROS_DOMAIN_ID, discovery kept
                                  on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), Fast DDS
  ``node_command`` / ``simulator_command``  the command lines of ``biased-mppi ros node`` / ``simulator``
  ``Process``                     one child process (own process group; stop = SIGINT, then SIGKILL)
  ``Peer``                        an rclpy node in this process, spun in a background thread: lifecycle
                                  transitions and parameter changes of another node (its standard
                                  services), publishing, and subscriptions that collect messages

Nothing here depends on the thrown box.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["ros_environment", "random_domain_id", "node_command", "simulator_command", "Process", "Peer",
           "TRANSITIONS"]

# lifecycle_msgs/msg/Transition ids
TRANSITIONS = {"configure": 1, "cleanup": 2, "activate": 3, "deactivate": 4, "shutdown": 5}


_RESERVED: dict[int, Any] = {}  # domain id -> the open lock file that reserves it for this process


def random_domain_id() -> int:
    """A ROS_DOMAIN_ID in 1..100 (the range Fast DDS maps to ports without clashes), drawn at random and
    reserved for this process (an exclusive lock on a file per id in the temp folder, released when the
    process ends), so that runs in parallel on one host never share one."""
    import fcntl
    import tempfile

    ids = list(range(1, 101))
    random.SystemRandom().shuffle(ids)
    for domain in ids:
        if domain in _RESERVED:
            continue
        handle = open(Path(tempfile.gettempdir()) / f"biased-mppi-ros-domain-{domain}.lock", "a")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _RESERVED[domain] = handle
        return domain
    raise RuntimeError("every ROS_DOMAIN_ID in 1..100 is reserved by another process on this host")


def ros_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment for a ROS process on ``domain_id``, discovery limited to this host."""
    env = dict(os.environ if base is None else base)
    env.update(ROS_DOMAIN_ID=str(int(domain_id)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               RMW_IMPLEMENTATION="rmw_fastrtps_cpp", PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; the discovery range says it
    return env


def _cli() -> list[str]:
    return [sys.executable, "-m", "biased_mppi.cli", "ros"]


def node_command(spec: str, name: str, settings: Mapping[str, Any] | None = None,
                 parameters: Mapping[str, Any] | None = None, autostart: bool = False) -> list[str]:
    """``biased-mppi ros node SPEC --name NAME --set k=v ... --param k=v ... [--autostart]``."""
    cmd = [*_cli(), "node", spec, "--name", name]
    for k, v in (settings or {}).items():
        cmd += ["--set", f"{k}={json.dumps(v)}"]
    for k, v in (parameters or {}).items():
        cmd += ["--param", f"{k}={json.dumps(v)}"]
    return cmd + (["--autostart"] if autostart else [])


def simulator_command(mocap_hz: float = 100.0, pose_noise: float = 0.0, watchdog_s: float = 0.3,
                      seed: int = 0) -> list[str]:
    return [*_cli(), "simulator", "--mocap-hz", str(mocap_hz), "--pose-noise", str(pose_noise),
            "--watchdog", str(watchdog_s), "--seed", str(seed)]


class Process:
    """A child process in its own process group, its output to ``log`` (a path) or discarded."""

    def __init__(self, command: Sequence[str], env: Mapping[str, str], log: str | Path | None = None):
        self.command, self.env, self.log = list(command), dict(env), log
        self.popen: subprocess.Popen | None = None
        self._file = None

    def start(self) -> Process:
        if self.log is not None:
            self._file = open(self.log, "ab")
        out = self._file or subprocess.DEVNULL
        self.popen = subprocess.Popen(self.command, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, start_new_session=True)
        return self

    @property
    def alive(self) -> bool:
        return self.popen is not None and self.popen.poll() is None

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGINT (a clean shutdown: the node sends its safe action), then SIGKILL after ``timeout``."""
        if self.popen is None:
            return None
        if self.alive:
            try:
                os.killpg(self.popen.pid, signal.SIGINT)
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.kill()
            except ProcessLookupError:
                pass
        return self._close()

    def kill(self) -> int | None:
        """SIGKILL, as a crash: nothing is sent on the way out."""
        if self.popen is not None and self.alive:
            try:
                os.killpg(self.popen.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.popen.wait()
        return self._close()

    def _close(self):
        if self._file is not None:
            self._file.close()
            self._file = None
        return None if self.popen is None else self.popen.returncode

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


class Peer:
    """An rclpy node of this process (its own context, on ``domain_id``), spun in a background thread.

    ``collect(topic, type)`` keeps every message received (a list, appended in the spin thread);
    ``publisher(topic, type)``; ``transition(node, name)`` and ``set_parameters(node, **values)`` call
    the standard services of the node named ``node``."""

    def __init__(self, domain_id: int, name: str = "biased_mppi_peer"):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor

        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(domain_id))
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name="biased-mppi-peer", daemon=True)
        self._thread.start()
        self._clients: dict = {}
        self._subscriptions: dict = {}

    def _spin(self):
        from rclpy.executors import ExternalShutdownException

        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()
        self._thread.join(timeout=2.0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ topics
    def collect(self, topic: str, msg_type, qos=10, keep: Callable[[Any], Any] | None = None) -> list:
        """Every message received on ``topic`` from now on, as ``(receive time, keep(msg) or msg)``."""
        received: list = []
        sub = self.node.create_subscription(msg_type, topic,
                                            lambda m: received.append((time.monotonic(), keep(m) if keep else m)), qos)
        self._subscriptions[id(received)] = sub
        return received

    def stop_collecting(self, received: list) -> None:
        """Destroy the subscription that fills ``received`` (a list from ``collect``)."""
        sub = self._subscriptions.pop(id(received), None)
        if sub is not None:
            self.node.destroy_subscription(sub)

    def publisher(self, topic: str, msg_type, qos=10):
        return self.node.create_publisher(msg_type, topic, qos)

    @staticmethod
    def wait_for(condition: Callable[[], Any], timeout: float, interval: float = 0.02):
        """Poll ``condition`` until it is truthy (returned) or ``timeout`` seconds pass (None)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            value = condition()
            if value:
                return value
            time.sleep(interval)
        return None

    # ------------------------------------------------------------------ services
    def _call(self, srv_type, service: str, request, timeout: float):
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(srv_type, service)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"service {service} not available after {timeout:g} s")
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            raise TimeoutError(f"{service} did not answer within {timeout:g} s")
        return future.result()

    def transition(self, node: str, name: str, timeout: float = 60.0) -> bool:
        """Ask ``node`` for a lifecycle transition (``TRANSITIONS``); whether it succeeded."""
        from lifecycle_msgs.srv import ChangeState

        request = ChangeState.Request()
        request.transition.id = TRANSITIONS[name]
        return bool(self._call(ChangeState, f"/{node}/change_state", request, timeout).success)

    def lifecycle_state(self, node: str, timeout: float = 10.0) -> str:
        from lifecycle_msgs.srv import GetState

        return self._call(GetState, f"/{node}/get_state", GetState.Request(), timeout).current_state.label

    def set_parameters(self, node: str, timeout: float = 10.0, **values) -> list[tuple[bool, str]]:
        """Set parameters of ``node``: one (successful, reason) per value."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        request = SetParameters.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return [(r.successful, r.reason) for r in self._call(SetParameters, f"/{node}/set_parameters", request,
                                                              timeout).results]

    def get_parameters(self, node: str, *names: str, timeout: float = 10.0) -> dict:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        request = GetParameters.Request(names=list(names))
        values = self._call(GetParameters, f"/{node}/get_parameters", request, timeout).values
        return {n: parameter_value_to_python(v) for n, v in zip(names, values)}

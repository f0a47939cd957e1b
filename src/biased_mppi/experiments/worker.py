"""One worker of a campaign: builds its scenario once, keeps one compiled (method, K) group, returns rows.

A worker lives in the parent process (``jobs=1``), in a spawned process or in a Ray actor; the
executors create it, the parent only ever receives its rows.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
import platform
import resource
import threading
import time
from collections.abc import Callable
from pathlib import Path

from biased_mppi._version import __version__
from biased_mppi.experiments.contract import RunSpec, Scenario, make_runner

__all__ = ["Worker", "single_thread_xla", "machine", "cpu_info"]


@functools.cache
def cpu_info() -> tuple[str, frozenset]:
    """(the CPU's model name, its feature flags) from /proc/cpuinfo on Linux; elsewhere platform's word for
    the processor (or the architecture) and no flags."""
    found = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key = line.split(":", 1)[0].strip()
            if key in ("model name", "flags") and key not in found:
                found[key] = line.split(":", 1)[1].strip()
    except OSError:
        pass
    model = found.get("model name") or platform.processor() or platform.machine()
    return model, frozenset(found.get("flags", "").split())


@functools.cache
def machine() -> str:
    """The machine a row was made on, as every row records it: the CPU model, its architecture, whether it
    has AVX-512 (XLA's CPU code differs with the instruction set, and so may the last float bits of a long
    closed loop) and the jaxlib version, e.g. "AMD EPYC (x86_64, avx512), jaxlib 0.10.2"."""
    cpu, flags = cpu_info()
    try:
        jaxlib = importlib.metadata.version("jaxlib")
    except importlib.metadata.PackageNotFoundError:
        jaxlib = "?"
    isa = ", avx512" if "avx512f" in flags else ""
    return f"{cpu} ({platform.machine()}{isa}), jaxlib {jaxlib}"


def single_thread_xla() -> None:
    """One XLA thread per worker: the workers, not XLA, use the cores (set before JAX starts)."""
    os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


class Worker:
    """Runs specs of one scenario; ``factory(**options)`` builds the scenario (a class, picklable)."""

    def __init__(self, factory: Callable[..., Scenario], options: dict):
        self.scenario = factory(**options)
        self._group: tuple | None = None
        self._runner: Callable[[int], dict] | None = None

    def run(self, spec: RunSpec) -> dict:
        """The finished row of ``spec``: its key, its metrics, the settings it ran with, its cost."""
        spec = RunSpec(*spec)
        group = (spec.method, spec.K)
        if group != self._group:  # one compiled group at a time keeps memory bounded
            self._runner = None
            self._runner = make_runner(self.scenario, spec.method, spec.K)
            self._group = group
        t0 = time.perf_counter()
        metrics = self._runner(spec.seed)
        return {
            **spec._asdict(),
            **metrics,
            "config": self.scenario.describe(spec.method, spec.K),
            "version": __version__,
            "machine": machine(),
            "wall_s": round(time.perf_counter() - t0, 4),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        }


# The worker of this process when it is a pool process (set by ``_init_process``).
_PROCESS_WORKER: Worker | None = None


PARENT_POLL_S = 1.0  # how often a worker process checks that the campaign that started it is alive


def _exit_with_parent(poll_s: float = PARENT_POLL_S) -> None:
    """A daemon thread that ends this worker process once its parent is gone (a campaign killed with
    SIGKILL or SIGTERM cannot shut its pool down: its workers would go on running episodes whose rows
    nobody stores, holding the cores)."""
    import multiprocessing

    started_by = multiprocessing.parent_process()  # known from the start, even if it is already gone
    parent = started_by.pid if started_by is not None else os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _init_process(factory: Callable[..., Scenario], options: dict) -> None:
    global _PROCESS_WORKER
    _exit_with_parent()
    single_thread_xla()
    _PROCESS_WORKER = Worker(factory, options)


def _run_in_process(spec: RunSpec) -> dict:
    assert _PROCESS_WORKER is not None, "_init_process was not called in this process"
    return _PROCESS_WORKER.run(spec)

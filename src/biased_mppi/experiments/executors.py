"""Executors: where a campaign's runs execute. The parent process always writes the results.

An executor turns pending ``RunSpec``s into finished rows, yielded one by one as they finish (in any
order); ``run_campaign`` appends each to the ``ResultsStore`` at once and reports progress, so
resumption, progress and Ctrl-C behave the same whatever runs the episodes.

  local: this process (``jobs=1``) or a pool of ``jobs`` spawned worker processes (the default).
  ray:   Ray core (optional extra ``biased-mppi[cluster]``): ``jobs`` actors on an existing cluster
         (``address``, e.g. ``"auto"``, ``"10.0.0.5:6379"`` or ``"ray://head:10001"``) or on a local
         Ray instance started here and stopped by ``close()``. Every node needs biased-mppi (same
         version) in the Python that Ray runs.

Each worker (process or actor) builds the scenario once and keeps one compiled (method, K) group at a
time; specs arrive grouped by (method, K) and are handed out in order, so each worker compiles each
group at most once. Ray is imported only when a ``RayExecutor`` is made.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
from collections import deque
from collections.abc import Iterator, Sequence
from typing import Any, Protocol

from biased_mppi.experiments.contract import RunSpec, ScenarioFactory
from biased_mppi.experiments.worker import Worker, _init_process, _run_in_process, single_thread_xla

__all__ = ["Executor", "LocalExecutor", "RayExecutor", "ExecutorUnavailable", "make_executor", "EXECUTORS"]

EXECUTORS = ("local", "ray")
RAY_HINT = "the ray executor needs Ray: pip install biased-mppi[cluster]"


class ExecutorUnavailable(RuntimeError):
    """The executor asked for cannot run here (e.g. Ray is not installed)."""


class Executor(Protocol):
    """Runs specs of one scenario and yields their rows as they finish."""

    name: str

    def rows(self, factory: ScenarioFactory, options: dict, specs: Sequence[RunSpec]) -> Iterator[dict]: ...

    def describe(self) -> str: ...

    def close(self) -> None: ...


class LocalExecutor:
    """This process (jobs = 1) or ``jobs`` spawned processes (JAX is not fork-safe)."""

    name = "local"

    def __init__(self, jobs: int = 1):
        self.jobs = max(1, int(jobs))

    def describe(self) -> str:
        return f"local, {self.jobs} worker process(es)" if self.jobs > 1 else "local, in-process"

    def rows(self, factory: ScenarioFactory, options: dict, specs: Sequence[RunSpec]) -> Iterator[dict]:
        if self.jobs <= 1:
            single_thread_xla()
            worker = Worker(factory, options)
            for spec in specs:
                yield worker.run(spec)
            return
        ctx = multiprocessing.get_context("spawn")
        pool = cf.ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx, initializer=_init_process,
                                      initargs=(factory, options))
        try:
            futures = [pool.submit(_run_in_process, spec) for spec in specs]  # already grouped by (method, K)
            for fut in cf.as_completed(futures):
                yield fut.result()
        except BaseException:  # Ctrl-C, a failed run, or the consumer stopped (GeneratorExit)
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)

    def close(self) -> None:
        pass


class _RayWorker:
    """A Ray actor's body: one ``Worker`` (the scenario built once, one compiled group at a time)."""

    def __init__(self, factory: ScenarioFactory, options: dict):
        single_thread_xla()
        self.worker = Worker(factory, options)

    def run(self, spec: tuple) -> dict:
        return self.worker.run(RunSpec(*spec))


def import_ray():
    """``ray``, or ExecutorUnavailable with the install hint."""
    try:
        import ray
    except ImportError:
        raise ExecutorUnavailable(RAY_HINT) from None
    return ray


class RayExecutor:
    """Ray actors, one CPU each; at most ``tasks_per_worker`` runs queued on an actor at a time."""

    name = "ray"

    def __init__(self, address: str | None = None, jobs: int | None = None, runtime_env: dict | None = None,
                 tasks_per_worker: int = 2):
        self._ray = import_ray()
        self.address = address
        self.jobs = jobs
        self.runtime_env = runtime_env
        self.tasks_per_worker = max(1, tasks_per_worker)
        self._started = False

    def _connect(self) -> Any:
        ray = self._ray
        if not ray.is_initialized():
            kwargs: dict[str, Any] = dict(log_to_driver=False, runtime_env=self.runtime_env)
            if self.address:
                ray.init(address=self.address, **kwargs)
            else:
                # address="local": a new instance, never a cluster already running on this machine
                ray.init(address="local", num_cpus=self.jobs, include_dashboard=False, **kwargs)
                self._started = True
        return ray

    def workers(self) -> int:
        ray = self._connect()
        return max(1, self.jobs or int(ray.cluster_resources().get("CPU", 1)))

    def describe(self) -> str:
        where = f"cluster at {self.address}" if self.address else "local Ray instance"
        return f"ray, {where}" + (f", {self.jobs} actor(s)" if self.jobs else "")

    def rows(self, factory: ScenarioFactory, options: dict, specs: Sequence[RunSpec]) -> Iterator[dict]:
        """Rows as they finish. A run whose actor dies (its node lost, killed) is queued again and runs on
        another actor; only when every actor is gone are new ones started (they wait for free CPUs)."""
        ray = self._connect()
        worker_cls = ray.remote(num_cpus=1)(_RayWorker)
        queue = deque(specs)
        actors: list[Any] = []
        in_flight: dict[Any, tuple[Any, RunSpec]] = {}  # object ref -> (actor, spec)

        def start_actors() -> None:
            actors.extend(worker_cls.remote(factory, options) for _ in range(min(self.workers(), len(queue))))

        def submit(actor) -> None:
            spec = queue.popleft()
            in_flight[actor.run.remote(tuple(spec))] = (actor, spec)

        def fill() -> None:
            for _ in range(self.tasks_per_worker):
                for actor in actors:
                    if queue and sum(a is actor for a, _ in in_flight.values()) < self.tasks_per_worker:
                        submit(actor)

        try:
            start_actors()
            fill()
            while in_flight:
                ready, _ = ray.wait(list(in_flight), num_returns=1)
                actor, spec = in_flight.pop(ready[0])
                try:
                    row = ray.get(ready[0])
                except ray.exceptions.RayTaskError as e:  # re-raise the run's own exception
                    raise e.as_instanceof_cause() from None
                except ray.exceptions.RayActorError:  # the actor died: its runs go back to the queue
                    lost = [ref for ref, (a, _) in in_flight.items() if a is actor]
                    queue.extendleft(reversed([spec] + [in_flight.pop(ref)[1] for ref in lost]))
                    if actor in actors:
                        actors.remove(actor)
                    if not actors:
                        start_actors()
                    fill()
                    continue
                if queue:
                    submit(actor)
                yield row
        finally:
            for actor in actors:  # also drops the runs still queued on them
                ray.kill(actor)

    def close(self) -> None:
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
        self._started = False


def make_executor(kind: str = "local", jobs: int | None = None, address: str | None = None,
                  runtime_env: dict | None = None) -> Executor:
    """An executor by name: ``local`` (``jobs`` processes, default 1) or ``ray``."""
    if kind == "local":
        if address:
            raise ValueError("--address is for the ray executor")
        return LocalExecutor(jobs or 1)
    if kind == "ray":
        return RayExecutor(address=address, jobs=jobs, runtime_env=runtime_env)
    raise ValueError(f"unknown executor {kind!r}; choose from {list(EXECUTORS)}")

"""Where a sweep's tasks run, behind one interface: ``backend.run(tasks)`` yields each task's
row as it finishes (any order); ``backend.close()`` stops the workers.

``backend.drain()`` yields the rows of the tasks still running (the driver's Ctrl-C).

- :class:`LocalBackend`: a ``ProcessPoolExecutor`` on this machine (``forkserver`` context:
  workers start clean, not as copies of the driver's threads); one worker runs in the driver's
  process. A worker process keeps its envs and planners (:mod:`hmpc_env.sweep.tasks`), so its
  solvers are built once and reused across grid points.
- :class:`RayBackend`: ``workers`` Ray actors, each holding its envs and planners; on an existing
  cluster (``address``: ``auto`` or ``ray://host:10001``) or a local Ray started here. The compiled
  solvers are cached on disk per node (``HMPC_CACHE_DIR``), so each node builds them once: the
  first actor on a node builds, the others wait on the build's file lock and load it.
  The actors run at their raylet's priority, as pool workers run at the driver's: Ray starts its
  worker processes at niceness +15 by default (``RAY_worker_niceness``), below every other job on
  the node, so that on a shared machine an episode in an actor waited for a core that a pool
  worker got (see :data:`ACTOR_ENV`).
"""
from __future__ import annotations

import signal
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from hmpc_env.errors import ConfigError
from hmpc_env.sweep.tasks import run_task


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the driver, which stops them after keeping the finished rows."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalBackend:
    name = "local"

    def __init__(self, workers: int = 1):
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None
        self._running: set = set()

    def run(self, tasks: list[dict]) -> Iterator[dict]:
        if self.workers <= 1:  # in this process: nothing runs beside the driver
            for task in tasks:
                yield run_task(task)
            return
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, wait

        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("forkserver"),
                                             initializer=_ignore_sigint)
        pool = self._pool
        # at most two tasks in flight per worker: a killed driver loses no more than those
        queue = list(reversed(tasks))
        running = self._running
        while queue or running:
            while queue and len(running) < 2 * self.workers:
                running.add(pool.submit(run_task, queue.pop()))
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                running.discard(fut)
                yield _result(fut)

    def drain(self) -> Iterator[dict]:
        """The rows of the tasks still running (after Ctrl-C: nothing new starts)."""
        from concurrent.futures import wait

        running, self._running = self._running, set()
        for fut in wait(running).done:
            try:
                yield fut.result()
            except Exception:  # noqa: BLE001, S112 - a lost task runs again on resume
                continue

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def _result(fut) -> dict:
    from concurrent.futures.process import BrokenProcessPool

    try:
        return fut.result()
    except BrokenProcessPool:
        raise ConfigError("a worker process died (killed, or out of memory); the finished rows are kept: "
                          "run the same command again to resume") from None


# Set in each actor's runtime env (merged with the job's, e.g. ``ray job submit --working-dir``): Ray's
# core worker calls nice(RAY_worker_niceness) at start-up, default 15; 0 keeps the raylet's niceness
# (a local Ray's raylet has the driver's: ``nice hmpc sweep --backend ray`` still lowers the sweep).
ACTOR_ENV = {"RAY_worker_niceness": "0"}


class _Worker:
    """A Ray actor: one process that keeps its envs and planners across tasks."""

    def __init__(self) -> None:
        _ignore_sigint()

    def run(self, task: dict) -> dict:
        return run_task(task)


class RayBackend:
    name = "ray"

    def __init__(self, address: str | None = None, workers: int = 1):
        try:
            import ray
        except ImportError:
            raise ConfigError("--backend ray needs Ray: pip install 'hmpc[ray]'") from None
        self.ray = ray
        self.workers = workers
        self._started = not ray.is_initialized()
        if self._started:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:  # a local Ray with one CPU per worker; its processes inherit this one's environment
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        self._running: dict = {}
        actor: Any = ray.remote(num_cpus=1, runtime_env={"env_vars": ACTOR_ENV})(_Worker)
        self.actors: list[Any] = [actor.remote() for _ in range(workers)]

    def run(self, tasks: list[dict]) -> Iterator[dict]:
        ray = self.ray
        queue = list(reversed(tasks))
        running = self._running  # object ref -> actor
        free = [a for a in self.actors if a not in running.values()]
        while queue or running:
            while queue and free:
                actor = free.pop()
                running[actor.run.remote(queue.pop())] = actor
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                free.append(running.pop(ref))
                try:
                    row = ray.get(ref)
                except ray.exceptions.RayActorError:
                    raise ConfigError("a Ray worker died; the finished rows are kept: run the same command "
                                      "again to resume") from None
                yield row

    def drain(self) -> Iterator[dict]:
        """The rows of the tasks still running (after Ctrl-C: nothing new starts)."""
        running, self._running = self._running, {}
        for ref in running:
            try:
                yield self.ray.get(ref)
            except Exception:  # noqa: BLE001, S112 - a lost task runs again on resume
                continue

    def close(self) -> None:
        for actor in self.actors:
            self.ray.kill(actor)
        self.actors = []
        if self._started:  # a local Ray this backend started
            self.ray.shutdown()


def make_backend(name: str, workers: int, address: str | None = None):
    if name == "local":
        if address:
            raise ConfigError("--address is for --backend ray")
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(address, workers)
    raise ConfigError(f"--backend {name!r}: expected local or ray")

"""Engines: who runs a suite's episodes. Here, in worker processes of this machine, or on Ray.

A suite's grid is cut into :class:`Task` s, each one policy spec on one scenario for a run of
seeds, which a worker runs as one batch of the core (:func:`~.episode.run_episodes`: one policy
call per step for all seeds where the policy allows it). An engine runs tasks and yields each
task's rows as it finishes, in whatever order; :func:`formation_env.suite.evaluate.evaluate` writes them as they
arrive, so a killed run keeps every finished task and resumes on any engine.

* :class:`LocalEngine` ``(workers=1)``: one worker runs in this process, task by task
  (the only engine that takes policy *factories*); more start
  worker processes (``spawn``: nothing inherited but the arguments).
* ``ray`` (:class:`scaleout.ray_engine.RayEngine`, outside this package, found by the entry
  point group :data:`ENTRY_POINT_GROUP`): tasks as Ray tasks of one CPU each, on a cluster or
  on a local Ray.

An engine is any object with ``name``, ``parallelism()`` (tasks at once) and ``run(tasks)``
(an iterator of each finished task's rows).

Every worker runs with one BLAS / OpenMP / torch thread: on dedicated cores that is the fastest
way to run many small episodes, and an SB3 policy call with two torch threads on a loaded
machine is 30-60 times slower than with one.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from .._validate import integer
from ..errors import InvalidArgumentError
from ..sim.scenario import Scenario
from .episode import Perturbation, episodes

#: environment variables that hold a worker to one thread (read when a library loads)
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@dataclass(frozen=True)
class Task:
    """One policy spec on one scenario for a run of seeds (plain values: picklable)."""

    policy: str
    scenario_id: str
    seeds: tuple[int, ...]
    perturbation: Perturbation
    scenario: Scenario | None = None   # travels only for a scenario registered in the caller alone


def task_rows(task: Task) -> list[dict]:
    """The rows of a task's episodes, its seeds run as one batch (:func:`~.episode.episodes`)."""
    return episodes(task.policy, task.scenario_id, task.seeds, task.perturbation, scenario=task.scenario)


def run_task(task: Task) -> list[dict]:
    """The rows of a task's episodes (what a worker runs)."""
    one_thread()
    return task_rows(task)


def one_thread() -> None:
    """Hold this process to one BLAS / OpenMP / torch thread (libraries loaded later included)."""
    for k, v in ONE_THREAD.items():
        os.environ[k] = v
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    torch = sys.modules.get("torch")                  # never imported here: only if a policy did
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)


@contextlib.contextmanager
def single_threaded():
    """One BLAS / OpenMP / torch thread inside the block, restored after (the in-process engine).

    An SB3 policy's call takes ~0.7 ms on one torch thread and 24-48 ms on two under load:
    the episodes are small and the threads only contend.
    """
    from threadpoolctl import threadpool_limits

    torch = sys.modules.get("torch")                  # imported by a policy built before, if any
    before = torch.get_num_threads() if torch is not None else None
    with threadpool_limits(1):
        if torch is not None:
            torch.set_num_threads(1)
        try:
            yield
        finally:
            if torch is not None:
                torch.set_num_threads(before)


def make_tasks(todo: Iterable[tuple[str, str, int]], specs: dict[str, str], perturbation: Perturbation,
               workers: int, scenarios: dict[str, Scenario] | None = None, per_worker: int = 4,
               most: int = 25) -> list[Task]:
    """Cut ``todo`` ``(label, scenario, seed)`` into tasks by (label, scenario), in order.

    A group is split so that there are at least ``per_worker`` tasks per worker (the load
    evens out) and none has more than ``most`` seeds (a kill loses little).
    """
    groups: dict[tuple[str, str], list[int]] = {}
    for label, sid, seed in todo:
        groups.setdefault((label, sid), []).append(seed)
    total = sum(len(s) for s in groups.values())
    size = max(1, min(most, math.ceil(total / max(1, per_worker * workers))))
    scenarios = scenarios or {}
    tasks = []
    for (label, sid), seeds in groups.items():
        for i in range(0, len(seeds), size):
            tasks.append(Task(specs[label], sid, tuple(seeds[i:i + size]), perturbation, scenarios.get(sid)))
    return tasks


def check_workers(workers) -> int:
    """``workers`` if it is an int >= 1, else a clear error."""
    return integer("workers", workers, low=1)


class LocalEngine:
    """Tasks on this machine: in this process (``workers=1``) or in ``workers`` processes."""

    name = "local"

    def __init__(self, workers: int = 1) -> None:
        self.workers = check_workers(workers)

    def parallelism(self) -> int:
        """How many tasks run at once (what the grid is cut for)."""
        return self.workers

    def run(self, tasks: list[Task]) -> Iterator[list[dict]]:
        """Each task's rows as it finishes."""
        if self.workers == 1:
            for task in tasks:
                with single_threaded():  # the policies were built before: torch, if used, is loaded
                    rows = task_rows(task)
                yield rows
            return
        import multiprocessing
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=one_thread) as pool:
            pending = {pool.submit(run_task, t) for t in tasks}
            try:
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in done:
                        yield f.result()
            finally:
                for f in pending:
                    f.cancel()


#: the entry-point group other engines register under: ``name = "module:Class"``, the class
#: taking ``(address=None, workers=None)`` (this package never imports them itself)
ENTRY_POINT_GROUP = "formation_env.engines"


def list_engines() -> list[str]:
    """``local`` and every engine registered under :data:`ENTRY_POINT_GROUP` (``ray``)."""
    from importlib.metadata import entry_points

    return ["local"] + sorted(ep.name for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name != "local")


def make_engine(name: str = "local", workers: int | None = None, address: str | None = None):
    """The engine ``formation-env evaluate --engine NAME [--workers K] [--address ADDR]`` uses."""
    if name == "local":
        if address is not None:
            raise InvalidArgumentError("--address is for --engine ray; the local engine runs on this machine")
        return LocalEngine(1 if workers is None else workers)
    from importlib.metadata import entry_points

    found = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
    if not found:
        raise InvalidArgumentError(f"engine must be one of {list_engines()}, got {name!r}")
    return found[0].load()(address=address, workers=workers)

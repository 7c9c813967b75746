"""The Ray engine of the evaluation suite: ``formation-env evaluate --engine ray``.

Each task (:class:`formation_env.suite.engines.Task`: one policy spec on one scenario for a run
of seeds) is a Ray task of one CPU running :func:`formation_env.suite.engines.run_task`; rows
come back as tasks finish. Outside :mod:`formation_env` (which never imports Ray), registered
under the entry point group ``formation_env.engines``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

from formation_env.errors import InvalidArgumentError
from formation_env.suite.engines import ONE_THREAD, Task, check_workers, run_task

__all__ = ["RayEngine", "require_ray"]


class RayEngine:
    """Tasks as Ray tasks of one CPU each: on a cluster (``address``) or a local Ray of ``workers`` CPUs.

    Every node needs this package (and what the policies need) installed in the Python that
    runs Ray; a scenario registered only in the calling process travels with its tasks.
    """

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        if address is not None and (not isinstance(address, str) or not address):
            raise InvalidArgumentError(f"address must be 'auto' or a Ray address like 'host:6379', got {address!r}")
        self.address = address
        self.workers = None if workers is None else check_workers(workers)
        self._started = False            # whether this engine started the Ray it runs on

    def parallelism(self) -> int:
        """The CPUs of the Ray this engine runs on (connecting to it, or starting it, now)."""
        self._start()
        import ray

        return max(1, int(ray.cluster_resources().get("CPU", 1)))

    def _start(self) -> None:
        ray = require_ray()
        if ray.is_initialized():
            return
        env = {"env_vars": dict(ONE_THREAD)}
        if self.address is not None:
            ray.init(address=self.address, runtime_env=env, log_to_driver=False)
        else:
            ray.init(num_cpus=self.workers or os.cpu_count(), runtime_env=env, include_dashboard=False,
                     log_to_driver=False)
        self._started = True

    def run(self, tasks: list[Task]) -> Iterator[list[dict]]:
        """Each task's rows as it finishes, in the order they finish; a Ray started here is stopped after."""
        self._start()
        import ray

        try:
            remote = ray.remote(num_cpus=1, max_retries=2)(run_task)
            pending = [remote.remote(t) for t in tasks]
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        finally:
            if self._started:
                ray.shutdown()
                self._started = False


def require_ray():
    """The ``ray`` module, or an error saying how to install it."""
    try:
        import ray
    except ImportError:
        raise InvalidArgumentError(
            "the ray engine needs Ray: bash scripts/setup.sh ray (or pip install -c constraints.txt -e '.[ray]')"
        ) from None
    return ray

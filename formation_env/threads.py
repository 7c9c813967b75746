"""Threads of the package's batched work: BLAS pinned when asked, compiled kernels split by rows.

**BLAS.** OpenBLAS starts a thread per core for a large enough product. The environments' steps
and the controllers' batches are many small products; on a busy 2-core machine a second thread
made the reference at B = 4,096 2.8 times slower than one. A step of the batched core
(:class:`~formation_env.Episodes`, every front end) and a batched call of a policy run under a
limit of ``blas_threads`` threads: ``EnvOptions(blas_threads=...)`` and
``policy.blas_threads``. The limit is taken for batches of :data:`PIN_ROWS` rows or more only
(smaller ones start no threads, and the limit costs microseconds), on the BLAS only (NumPy's
OpenBLAS), and the previous setting comes back after the call.

The default, ``None``, leaves BLAS as it is: on an idle machine here one thread was slower
than two in the reference loop at B = 64 (41,600-44,500 against 49,200-52,200 steps/s,
``benchmarks/ab_reference_loop.py``, two alternations) and no faster at 4,096, and what it buys
under load is not measured yet.

**Compiled kernels.** The reference's compiled step works row by row, and rows do not interact,
and so do the batched core's compiled per-step kernels (costs, geometry, packing the states,
and the fused step of a large batch).
A batch of :data:`SPLIT_ROWS` rows or more is cut into contiguous blocks, one per thread
(:func:`over_rows`; the kernels release the GIL). Each row's arithmetic is the same whatever
the cut, so the results are bit for bit those of one thread. ``EnvOptions(kernel_threads=...)``
and ``policy.kernel_threads`` set the number for a step and a policy call: ``None`` (default)
takes the setting of the call around it (a policy called inside a step takes the step's), and
every CPU this process may run on where nothing is set, as torch and XLA do by default; 1
keeps the work on the caller's thread (set it in each of many worker processes). The threads
are Python threads of a pool made per process (a forked child makes its own), not numba's
parallel layer, whose OpenMP backend is not safe across ``fork``.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
from concurrent.futures import ThreadPoolExecutor

#: batches of at least this many rows run under the limit
PIN_ROWS = 64
#: the default number of BLAS threads of a step or a policy call (None: as BLAS is set)
DEFAULT_BLAS_THREADS = None

#: batches of at least this many rows are split across kernel threads
SPLIT_ROWS = 512
#: the default number of threads of a compiled batch (None: every CPU this process may use)
DEFAULT_KERNEL_THREADS = None

_controller = None
_kernel_threads: contextvars.ContextVar[int | None] = contextvars.ContextVar("kernel_threads", default=None)
_pool: tuple[int, int, ThreadPoolExecutor] | None = None     # (pid, workers, pool)


def blas_limit(threads: int | None, rows: int):
    """A context in which BLAS uses at most ``threads`` threads (a no-op for small batches or None)."""
    global _controller
    if threads is None or rows < PIN_ROWS:
        return contextlib.nullcontext()
    if _controller is None:              # made once numpy's BLAS is loaded (finding it takes ms)
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller.limit(limits=threads, user_api="blas")


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity where the OS tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                     # not Linux
        return max(1, os.cpu_count() or 1)


def _executor(workers: int) -> ThreadPoolExecutor:
    """This process's pool of at least ``workers`` threads (a forked child makes its own)."""
    global _pool
    pid = os.getpid()
    if _pool is None or _pool[0] != pid or _pool[1] < workers:
        if _pool is not None and _pool[0] == pid:
            _pool[2].shutdown(wait=False)               # its idle threads end; a bigger pool replaces it
        _pool = (pid, workers, ThreadPoolExecutor(workers, thread_name_prefix="formation_env-rows"))
    return _pool[2]


@contextlib.contextmanager
def kernel_limit(threads: int | None):
    """A context in which :func:`over_rows` splits batches across ``threads`` threads (None: as set around it)."""
    if threads is None:
        yield
        return
    from ._validate import integer

    token = _kernel_threads.set(integer("kernel_threads", threads, low=1))
    try:
        yield
    finally:
        _kernel_threads.reset(token)


_NO_LIMIT = contextlib.nullcontext()


def batch_threads(blas: int | None, kernel: int | None, rows: int):
    """:func:`blas_limit` and :func:`kernel_limit` together: the threads of one batched step or call.

    Batches too small for either limit to matter get a shared no-op context (one row's step is
    a few hundred microseconds: entering two generator contexts was measurable there).
    """
    if rows < PIN_ROWS:
        return _NO_LIMIT
    if kernel is None or rows < SPLIT_ROWS:
        return blas_limit(blas, rows)
    return _both(blas, kernel, rows)


@contextlib.contextmanager
def _both(blas, kernel, rows):
    with blas_limit(blas, rows), kernel_limit(kernel):
        yield


def kernel_threads() -> int:
    """The threads :func:`over_rows` would use now: the setting in force, else :func:`usable_cpus`."""
    threads = _kernel_threads.get()
    return usable_cpus() if threads is None else threads


def over_rows(work, rows: int) -> None:
    """Call ``work(lo, hi)`` on contiguous blocks covering ``range(rows)``, one block per thread.

    As many threads as :func:`kernel_threads`, each block at least half :data:`SPLIT_ROWS` rows.
    Fewer than :data:`SPLIT_ROWS` rows, one thread, or kernels running as plain Python (no
    numba, or ``NUMBA_DISABLE_JIT``: the GIL would serialise them) run as one call on this
    thread. ``work`` must write only rows ``lo:hi`` of its outputs; the first error a block
    raises is raised here, after every block has ended.
    """
    if rows < SPLIT_ROWS:                                    # the usual small batch: nothing to look up
        work(0, rows)
        return
    from .compiled.jit import JIT

    n = min(kernel_threads(), rows // (SPLIT_ROWS // 2)) if JIT else 1
    if n <= 1:
        work(0, rows)
        return
    cuts = [rows * i // n for i in range(n + 1)]
    futures = [_executor(n - 1).submit(work, cuts[i], cuts[i + 1]) for i in range(1, n)]
    error = None
    try:
        work(cuts[0], cuts[1])                               # this thread takes the first block
    except BaseException as exc:                             # noqa: BLE001 - re-raised below, after the others end
        error = exc
    for f in futures:
        exc = f.exception()
        error = error or exc
    if error is not None:
        raise error

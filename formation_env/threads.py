"""BLAS threads, pinned where the package's batched work runs, when asked.

OpenBLAS starts a thread per core for a large enough product. The environments' steps and
the controllers' batches are many small products; on a busy 2-core machine a second thread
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
"""

from __future__ import annotations

import contextlib

#: batches of at least this many rows run under the limit
PIN_ROWS = 64
#: the default number of BLAS threads of a step or a policy call (None: as BLAS is set)
DEFAULT_BLAS_THREADS = None

_controller = None


def blas_limit(threads: int | None, rows: int):
    """A context in which BLAS uses at most ``threads`` threads (a no-op for small batches or None)."""
    global _controller
    if threads is None or rows < PIN_ROWS:
        return contextlib.nullcontext()
    if _controller is None:              # made once numpy's BLAS is loaded (finding it takes ms)
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller.limit(limits=threads, user_api="blas")

"""A hang guard for tests: a hang fails, slowness does not (speed is for the benchmarks).

These machines are noisy, so no test asserts a wall-clock budget; a call that has not returned
after ``HANG`` seconds is a hang (release 0.1's solver ran for 13 minutes on a stiff game).
"""

from __future__ import annotations

import contextlib
import signal

HANG = 120  # seconds one call may take before it counts as a hang


class Hang(TimeoutError):
    """A guarded block ran past its time (its own class: a call's own TimeoutError is not a hang)."""


@contextlib.contextmanager
def no_hang(seconds: float = HANG):
    """Raise :class:`Hang` if the block runs longer than ``seconds`` (an outer guard wins)."""
    if signal.getitimer(signal.ITIMER_REAL)[0] > 0:
        yield
        return

    def on_alarm(*_):
        raise Hang(f"hung: over {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)

"""A dependency-free progress bar for long work (written to stderr)."""

from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress(total, "label") as bar: ... bar.update()``; silent if ``enabled`` is False."""

    def __init__(self, total: int, label: str = "", *, enabled: bool = True, stream=None) -> None:
        self.total, self.label, self.enabled = max(int(total), 1), label, enabled
        self.stream = stream or sys.stderr
        self.done = 0
        self._t0 = time.perf_counter()
        self._last = -1.0

    def __enter__(self) -> Progress:
        self._draw(force=True)
        return self

    def update(self, n: int = 1) -> None:
        self.done = min(self.done + n, self.total)
        self._draw()

    def _draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < 0.1 and self.done < self.total:
            return
        self._last = now
        frac = self.done / self.total
        bar = "#" * int(30 * frac)
        el = now - self._t0
        self.stream.write(f"\r{self.label} [{bar:<30}] {self.done}/{self.total} {el:5.1f}s")
        self.stream.flush()

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self._draw(force=True)
            self.stream.write("\n")
            self.stream.flush()

"""The progress bar of long work (tqdm, on stderr): count, rate and an ETA.

Drawn only on a terminal unless asked (``enabled=True``), so a redirected log gets no
carriage-return line of many kilobytes; ``enabled=False`` never draws.
"""

from __future__ import annotations

import sys

from tqdm.auto import tqdm


class Progress:
    """``with Progress(total, "label") as bar: ... bar.update()``.

    Parameters
    ----------
    total : int
    label : str
    enabled : bool or None
        True: always draw; False: never; None (default): only when ``stream`` is a terminal.
    stream : file, optional
        Where to draw (stderr by default).
    """

    def __init__(self, total: int, label: str = "", *, enabled: bool | None = None, stream=None) -> None:
        self.total, self.label = max(int(total), 1), label
        stream = stream or sys.stderr
        disable = (not _is_terminal(stream)) if enabled is None else not enabled
        self._bar = tqdm(total=self.total, desc=label, file=stream, disable=disable, dynamic_ncols=True,
                         mininterval=0.5, smoothing=0.05, leave=True)
        self.enabled = not disable
        self.done = 0

    def __enter__(self) -> Progress:
        return self

    def update(self, n: int = 1) -> None:
        n = min(n, self.total - self.done)
        self.done += n
        self._bar.update(n)

    def __exit__(self, *exc) -> None:
        self._bar.close()


def _is_terminal(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False

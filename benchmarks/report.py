"""A benchmark script's table: printed, and written whole to a file when one is named."""

from __future__ import annotations

from pathlib import Path

from formation_env.suite.evaluate import write_atomic


def emit(text: str, out: str | None) -> None:
    """Print ``text``; with ``out``, also write it there, whole or not at all."""
    print(text)
    if out:
        write_atomic(Path(out), text + "\n")

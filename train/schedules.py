"""Annealed hyperparameters in JSON configs, in rl-baselines3-zoo's spelling.

A config's ``algo_kwargs`` can give ``learning_rate`` or ``clip_range`` as ``"lin_<start>"``
(e.g. ``"lin_0.0003"``): the value falls linearly from ``start`` at the run's first step to 0
at its last (``total_steps``; a resumed run continues the same line:
``tests/test_train.py``). Any other string is refused, with what was expected.
"""

from __future__ import annotations

from stable_baselines3.common.utils import LinearSchedule

from formation_env.errors import InvalidArgumentError

SCHEDULED = ("learning_rate", "clip_range")
PREFIX = "lin_"


def _start(key: str, value: str) -> float:
    text = value[len(PREFIX):] if value.startswith(PREFIX) else None
    try:
        start = float(text) if text is not None else None
    except ValueError:
        start = None
    if start is None or not start > 0 or start == float("inf"):
        raise InvalidArgumentError(f"algo_kwargs[{key!r}] must be a number or 'lin_<start>' with a finite start "
                                   f"> 0 (linear decay to 0 over the run), got {value!r}")
    return start


def check(algo_kwargs: dict) -> None:
    """Raise on a scheduled key whose string is not ``lin_<start>``."""
    for key in SCHEDULED:
        if isinstance(algo_kwargs.get(key), str):
            _start(key, algo_kwargs[key])


def resolve(algo_kwargs: dict) -> dict:
    """``algo_kwargs`` with every ``"lin_<start>"`` replaced by SB3's picklable linear schedule."""
    out = dict(algo_kwargs)
    for key in SCHEDULED:
        if isinstance(out.get(key), str):
            out[key] = LinearSchedule(_start(key, out[key]), 0.0, 1.0)
    return out

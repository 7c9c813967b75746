"""Intervals for RL results: over (training seed, episode) pairs, or over one run's episodes.

No SB3 or torch at import; rliable is imported where it is used (the ``train`` extra).
"""

from __future__ import annotations

import numpy as np

#: bootstrap resamples of every interval
REPS = 2000


def stratified_interval(scores: np.ndarray, statistic, reps: int = REPS) -> tuple[float, float, float]:
    """rliable's point estimate and 95 % stratified-bootstrap interval of ``statistic`` over a
    (runs, episodes) matrix: runs resampled within each episode. rliable draws from numpy's
    global generator: seed it (``np.random.seed``) for a repeatable interval."""
    from rliable import library as rly

    point, ci = rly.get_interval_estimates({"x": scores}, lambda s: np.array([statistic(s)]), reps=reps)
    return float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0])


def episode_interval(values: np.ndarray, reps: int = REPS, seed: int = 0) -> tuple[float, float, float]:
    """The mean of one run's per-episode ``values`` and its 95 % percentile-bootstrap interval
    (episodes resampled with replacement; its own generator, seeded by ``seed``)."""
    x = np.asarray(values, float)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f"values must be one run's per-episode numbers (1-d, at least 2), got shape {x.shape}")
    idx = np.random.default_rng(seed).integers(0, x.size, size=(reps, x.size))
    low, high = np.percentile(x[idx].mean(axis=1), [2.5, 97.5])
    return float(x.mean()), float(low), float(high)

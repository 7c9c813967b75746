"""Relative quantities of one state, shared by the costs, the contacts and the observations.

Each step needs the vehicles' errors to their slots and their distances to the obstacles in
three places (running costs, clearances, observations); :func:`geometry` computes them once
and :class:`~formation_env.core.BatchCore` keeps the result until the state changes.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np


class Geometry(NamedTuple):
    """Relative quantities of a batch of states (read-only use).

    Attributes
    ----------
    err : ndarray (B, N, 2m)
        ``[p - p_d, v - v_d]``: every vehicle's position and velocity error to its slot.
    obs_rel : ndarray (B, N, K, m)
        ``c_k - p_i``: obstacle centres relative to each vehicle.
    obs_dist : ndarray (B, N, K)
        ``|c_k - p_i|``: centre distances.
    veh_dist : ndarray (B, N, N - 1) or None
        ``|p_j - p_i|`` to every other vehicle j (in index order, j != i), when asked for
        (small batches: it is B N^2 entries).
    """

    err: np.ndarray
    obs_rel: np.ndarray
    obs_dist: np.ndarray
    veh_dist: np.ndarray | None = None

    @property
    def pos_err(self) -> np.ndarray:
        """``p - p_d`` (B, N, m), a view."""
        return self.err[..., : self.err.shape[-1] // 2]

    @property
    def vel_err(self) -> np.ndarray:
        """``v - v_d`` (B, N, m), a view."""
        return self.err[..., self.err.shape[-1] // 2:]


def geometry(p, v, p_d, v_d, obs_p, *, vehicle_distances: bool = False) -> Geometry:
    """:class:`Geometry` of positions and velocities ``(B, N, m)``, slots and obstacles ``(B, K, m)``."""
    err = np.concatenate([p - p_d, v - v_d], axis=-1)
    if not vehicle_distances:
        rel = obs_p[:, None] - p[:, :, None]
        return Geometry(err, rel, norm(rel))
    # the other vehicles and the obstacles as one set of points: one difference and one root for
    # both; two flat gathers are cheaper than a 4-D broadcast for these small arrays (same values)
    B, N, m = p.shape
    pts = np.concatenate([p, obs_p], axis=1)                                        # (B, N + K, m)
    M = pts.shape[1] - 1
    i, j = _pairs(N, M + 1)
    rel = (pts.take(j, axis=1) - pts.take(i, axis=1)).reshape(B, N, M, m)           # (B, N, N - 1 + K, m)
    dist = norm(rel)
    return Geometry(err, rel[:, :, N - 1:], dist[:, :, N - 1:], dist[:, :, :N - 1])


@functools.cache
def _pairs(N: int, M: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices ``(i, j)`` of the pairs i < N, j < M, j != i, row i major."""
    i, j = np.nonzero(~np.eye(N, M, dtype=bool))
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last (short) axis.

    The root of :func:`sq_norm`, not ``np.hypot``: hypot saves a call on small arrays but is a
    scalar libm call per entry, 6-8 % of a vector-env step at B = 4,096.
    """
    return np.sqrt(sq_norm(x))


def sq_norm(x: np.ndarray) -> np.ndarray:
    """Squared norm over the last (short) axis, written out: faster than a reduction over it."""
    out = x[..., 0] * x[..., 0]
    for a in range(1, x.shape[-1]):
        out = out + x[..., a] * x[..., a]
    return out

"""Relative quantities of one state, shared by the costs, the contacts and the observations.

Each step needs the vehicles' errors to their slots and their distances to the obstacles in
three places (running costs, clearances, observations); :func:`geometry` computes them once
and :class:`~formation_env.sim.core.BatchCore` keeps the result until the state changes.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from .fastpaths import relative, sq_norm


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
    slot_dist : ndarray (B, N)
        ``|p_i - p_d,i|``.
    veh_dist : ndarray (B, N, N - 1) or None
        ``|p_j - p_i|`` to every other vehicle j (in index order, j != i), when asked for
        (small batches: it is B N^2 entries).
    """

    err: np.ndarray
    obs_rel: np.ndarray
    obs_dist: np.ndarray
    slot_dist: np.ndarray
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
    if not vehicle_distances:
        err, rel, dist, slot = relative(p, v, p_d, v_d, obs_p)
        return Geometry(err, rel, dist, slot)
    err = np.concatenate([p - p_d, v - v_d], axis=-1)
    # the other vehicles, the obstacles and the own slot as one set of points: one difference and
    # one root for all; two flat gathers are cheaper than a 4-D broadcast at these sizes (same values)
    B, N, m = p.shape
    K = obs_p.shape[1]
    pts = np.concatenate([p, obs_p, p_d], axis=1)                                   # (B, 2N + K, m)
    i, j = _pairs(N, K)
    rel = (pts.take(j, axis=1) - pts.take(i, axis=1)).reshape(B, N, N + K, m)       # others, obstacles, slot
    dist = norm(rel)
    return Geometry(err, rel[:, :, N - 1:-1], dist[:, :, N - 1:-1], dist[:, :, -1], dist[:, :, :N - 1])


@functools.cache
def _pairs(N: int, K: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices ``(i, j)`` into ``[p (N), obstacles (K), slots (N)]``, row i major: for every
    vehicle i the other vehicles, the obstacles, then its own slot."""
    j = [[b for b in range(N) if b != a] + list(range(N, N + K)) + [N + K + a] for a in range(N)]
    out = np.repeat(np.arange(N), N + K), np.array(j, dtype=np.intp).reshape(-1)
    for x in out:
        x.setflags(write=False)
    return out


def surface_distances(obs_dist, obs_r, present) -> np.ndarray:
    """Distances (B, N, K) from the vehicles' centres to the obstacles' surfaces, ``inf`` where absent.

    ``obs_dist`` (B, N, K) as :class:`Geometry` has it, radii and presence (B, K).
    """
    return np.where(present[:, None, :], obs_dist - obs_r[:, None, :], np.inf)


def norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last (short) axis.

    The root of :func:`sq_norm`, not ``np.hypot``: hypot saves a call on small arrays but is a
    scalar libm call per entry, 6-8 % of a vector-env step at B = 4,096.
    """
    return np.sqrt(sq_norm(x))

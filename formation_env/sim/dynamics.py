"""Batched double-integrator physics: the only place the vehicles move.

Shape contract (used by every front end)
----------------------------------------
``p``, ``v``, ``a`` are arrays shaped ``(batch, vehicles, m)``: positions [m], velocities
[m/s] and accelerations [m/s^2] of every vehicle of every copy, with m = 2 (planar, default)
or m = 3. Any leading shape works as long as ``p``, ``v`` and ``a`` broadcast together.

The step is the exact zero-order-hold discretisation of ``p' = v, v' = a``: with ``a`` held
constant over ``dt``, ``p+ = p + v dt + a dt^2 / 2`` and ``v+ = v + a dt`` (no integration
error, whatever ``dt``).
"""

from __future__ import annotations

import numpy as np


def step(p: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Advance positions and velocities by one zero-order-hold step.

    Parameters
    ----------
    p, v, a : ndarray, shape (..., N, m)
        Positions [m], velocities [m/s], accelerations held over the step [m/s^2].
    dt : float
        Step length [s].

    Returns
    -------
    p_next, v_next : ndarray
        New arrays; the inputs are not modified.
    """
    return p + dt * v + (0.5 * dt * dt) * a, v + dt * a


def zoh_matrices(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis, per-vehicle ZOH matrices ``(Phi, Gamma)`` of the state ``[p, v]``.

    ``[p, v]+ = Phi [p, v] + Gamma a`` with ``Phi = [[1, dt], [0, 1]]`` and
    ``Gamma = [[dt^2/2], [dt]]``; :func:`step` is the same map, written out.
    """
    return np.array([[1.0, dt], [0.0, 1.0]]), np.array([[0.5 * dt * dt], [dt]])

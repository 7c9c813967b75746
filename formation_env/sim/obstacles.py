"""Circular (spherical for m = 3) obstacles: static, moving at constant velocity, appearing.

An obstacle's centre at time t is ``center + velocity * t`` (``center`` is where it is at
t = 0, whether or not it has appeared). Before ``appear_time`` it is neither seen nor
touched: it is absent from the controller's view and from the collision metrics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import MAX_MAGNITUDE, at_most, finite_array, frozen, positive
from ..errors import ShapeError


@dataclass(frozen=True, eq=False)
class Obstacle:
    """One obstacle.

    Parameters
    ----------
    center : array_like (m,)
        Position at t = 0 [m].
    radius : float
        Radius [m], > 0.
    velocity : array_like (m,), optional
        Constant velocity [m/s]; zero (static) by default.
    appear_time : float, optional
        Time [s] at which it appears; 0 (present from the start) by default.
    """

    center: np.ndarray
    radius: float
    velocity: np.ndarray | None = None
    appear_time: float = 0.0

    def __post_init__(self) -> None:
        c = finite_array("center", self.center, ndim=1, max_abs=MAX_MAGNITUDE)
        if not 1 <= c.shape[0] <= 3:
            raise ShapeError(f"center must have 1, 2 or 3 coordinates (m), got {c.shape[0]}")
        v = np.zeros_like(c) if self.velocity is None else finite_array(
            "velocity", self.velocity, shape=c.shape, max_abs=MAX_MAGNITUDE)
        object.__setattr__(self, "center", frozen(c))
        object.__setattr__(self, "velocity", frozen(v))
        object.__setattr__(self, "radius", at_most("radius", positive("radius", self.radius), MAX_MAGNITUDE,
                                                   "the package's scale is metres"))
        object.__setattr__(self, "appear_time", positive("appear_time", self.appear_time,
                                                         allow_zero=True))

    @property
    def kind(self) -> str:
        """``"static"``, ``"moving"`` or ``"appearing"`` (appearing wins)."""
        if self.appear_time > 0:
            return "appearing"
        return "moving" if np.any(self.velocity != 0) else "static"


def stack(obstacles, m: int) -> dict[str, np.ndarray]:
    """Arrays ``center (K, m)``, ``velocity (K, m)``, ``radius (K,)``, ``appear (K,)``."""
    K = len(obstacles)
    out = {
        "center": np.zeros((K, m)), "velocity": np.zeros((K, m)),
        "radius": np.zeros(K), "appear": np.zeros(K),
    }
    for k, ob in enumerate(obstacles):
        out["center"][k] = ob.center
        out["velocity"][k] = ob.velocity
        out["radius"][k] = ob.radius
        out["appear"][k] = ob.appear_time
    return out


def at_time(arrays: dict[str, np.ndarray], t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (..., K, m), velocities (..., K, m) and presence (..., K) at times t (...).

    ``arrays`` as from :func:`stack` (shared by every time), or with a leading axis matching
    t's (one set per batch row, as :class:`~formation_env.sim.core.BatchCore` keeps them).
    """
    t = np.asarray(t, dtype=float)
    pos = arrays["center"] + arrays["velocity"] * t[..., None, None]
    vel = arrays["velocity"]
    if vel.shape != pos.shape:  # shared arrays, several times: one velocity view per time
        vel = np.broadcast_to(vel, pos.shape)
    present = t[..., None] >= arrays["appear"]
    return pos, vel, present

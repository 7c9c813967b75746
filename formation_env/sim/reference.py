"""Reference trajectories of the leader: position, velocity and acceleration at time t.

Every reference maps times ``t`` of shape (...) to ``(p, v, a)`` each shaped (..., m). The
acceleration is fed forward to every vehicle, which keeps the error dynamics linear and
time-invariant for curved references too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.interpolate

from .._validate import MAX_MAGNITUDE, at_most, finite_array, frozen, positive, real
from ..errors import InvalidArgumentError


@dataclass(frozen=True, eq=False)
class StraightLine:
    """Constant-velocity line ``p(t) = start + velocity t`` (the thesis's trajectory)."""

    start: np.ndarray
    velocity: np.ndarray

    def __post_init__(self) -> None:
        s = finite_array("start", self.start, ndim=1, max_abs=MAX_MAGNITUDE)
        v = finite_array("velocity", self.velocity, shape=(s.shape[0],), max_abs=MAX_MAGNITUDE)
        object.__setattr__(self, "start", frozen(s))
        object.__setattr__(self, "velocity", frozen(v))

    @property
    def dim(self) -> int:
        return self.start.shape[0]

    def __call__(self, t):
        t = np.asarray(t, dtype=float)[..., None]
        p = self.start + self.velocity * t
        return p, np.broadcast_to(self.velocity, p.shape).copy(), np.zeros_like(p)


@dataclass(frozen=True, eq=False)
class Circle:
    """Circle of ``radius`` [m] about ``center`` in the x-y plane, at ``speed`` [m/s].

    Counter-clockwise for positive speed, starting at angle ``phase`` [rad].
    """

    center: np.ndarray
    radius: float
    speed: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        c = finite_array("center", self.center, ndim=1, max_abs=MAX_MAGNITUDE)
        if c.shape[0] not in (2, 3):
            raise InvalidArgumentError(f"a circle needs m = 2 or 3, got center of length {c.shape[0]}")
        object.__setattr__(self, "center", frozen(c))
        scale = "the package's scale is metres and seconds"
        object.__setattr__(self, "radius", at_most("radius", positive("radius", self.radius), MAX_MAGNITUDE, scale))
        sp = real("speed", self.speed)
        if sp == 0 or abs(sp) > MAX_MAGNITUDE:
            raise InvalidArgumentError(f"speed must be non-zero and at most {MAX_MAGNITUDE:g} in magnitude "
                                       f"(counter-clockwise if > 0), got {self.speed!r}")
        object.__setattr__(self, "speed", sp)
        object.__setattr__(self, "phase", real("phase", self.phase))
        # a tiny radius turns a finite speed into an infinite turn rate (then NaN at t = 0)
        w, a = abs(sp) / self.radius, sp * sp / self.radius
        if not (w <= MAX_MAGNITUDE and a <= MAX_MAGNITUDE):
            raise InvalidArgumentError(
                f"a circle of radius {self.radius!r} m at speed {sp!r} m/s turns at {w:.3g} rad/s with a "
                f"centripetal acceleration of {a:.3g} m/s^2; both must be at most {MAX_MAGNITUDE:g} ({scale})")

    @property
    def dim(self) -> int:
        return self.center.shape[0]

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        w = self.speed / self.radius
        th = self.phase + w * t
        c, s = np.cos(th), np.sin(th)
        zero = np.zeros_like(th)
        r = self.radius
        planar = [np.stack([r * c, r * s], -1), np.stack([-r * w * s, r * w * c], -1),
                  np.stack([-r * w * w * c, -r * w * w * s], -1)]
        if self.dim == 3:
            planar = [np.concatenate([x, zero[..., None]], -1) for x in planar]
        return self.center + planar[0], planar[1], planar[2]


@dataclass(frozen=True, eq=False)
class Waypoints:
    """A smooth path through ``points`` (K, m) at about ``speed`` [m/s].

    A clamped cubic spline in time, with knots spaced by distance / speed, starting and
    ending at rest-free constant velocity: the velocity at both ends points along the first
    and last legs at ``speed``. After the last knot the reference continues in a straight
    line with the final velocity.
    """

    points: np.ndarray
    speed: float

    def __post_init__(self) -> None:
        pts = finite_array("points", self.points, ndim=2, max_abs=MAX_MAGNITUDE)
        if pts.shape[0] < 2:
            raise InvalidArgumentError(f"points needs at least 2 waypoints, got {pts.shape[0]}")
        legs = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if np.any(legs <= 0):
            raise InvalidArgumentError("consecutive waypoints must differ")
        object.__setattr__(self, "points", frozen(pts))
        sp = at_most("speed", positive("speed", self.speed), MAX_MAGNITUDE, "the package's scale is metres and seconds")
        object.__setattr__(self, "speed", sp)
        with np.errstate(over="ignore", divide="ignore"):
            knots = np.concatenate([[0.0], np.cumsum(legs) / sp])
        if not (np.all(np.isfinite(knots)) and np.all(np.diff(knots) > 0)):   # a subnormal speed overflows
            raise InvalidArgumentError(f"speed {sp!r} m/s is too slow for these waypoints: the path's times "
                                       f"overflow; use a faster one")
        v0 = (pts[1] - pts[0]) / legs[0] * sp
        v1 = (pts[-1] - pts[-2]) / legs[-1] * sp
        spline = scipy.interpolate.CubicSpline(knots, pts, bc_type=((1, v0), (1, v1)))
        object.__setattr__(self, "_spline", spline)
        object.__setattr__(self, "_end", (knots[-1], pts[-1], v1))

    @property
    def dim(self) -> int:
        return self.points.shape[1]

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        t_end, p_end, v_end = self._end
        tc = np.clip(t, 0.0, t_end)  # inside the spline's domain; beyond: straight line
        sp = self._spline
        p, v, a = sp(tc), sp(tc, 1), sp(tc, 2)
        after = (t > t_end)[..., None]
        p = np.where(after, p_end + v_end * (t - t_end)[..., None], p)
        v = np.where(after, v_end, v)
        a = np.where(after, 0.0, a)
        return p, v, a

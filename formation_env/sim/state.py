"""The documented global state vector: everything the reference controller needs.

Layout of one state vector (float64), for N vehicles in R^m and K obstacle slots:

============  =========  ===========================================================
entries       size       meaning
============  =========  ===========================================================
``z``         2 N m      team state ``[p_0, v_0, p_1, v_1, ...]`` [m, m/s]
``z_d``       2 N m      desired state, same order: slot ``p_ref + offset_i``, ``v_ref``
``a_ref``     m          reference acceleration, fed forward [m/s^2]
``obstacles`` K (2m+2)   per obstacle: position (m), velocity (m), radius, present (0/1)
``t``         1          time [s]
============  =========  ===========================================================

An absent obstacle (not yet appeared) has ``present = 0``; its other entries are still
filled in. Batches stack states along a leading axis: ``(B, state_dim)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ArgumentTypeError, InvalidArgumentError, ShapeError


@dataclass(frozen=True)
class StateLayout:
    """Index arithmetic for the global state of ``n`` vehicles, ``m`` axes, ``k`` obstacles."""

    n: int
    m: int
    k: int

    @property
    def dim(self) -> int:
        """Length of one state vector."""
        return 4 * self.n * self.m + self.m + self.k * (2 * self.m + 2) + 1

    def names(self) -> list[str]:
        """A name for every entry, e.g. ``"z.v_3.y"`` or ``"obstacle_1.radius"``."""
        ax = "xyz"[: self.m] if self.m > 1 else "x"
        out = []
        for part in ("z", "z_d"):
            for i in range(self.n):
                out += [f"{part}.p_{i}.{a}" for a in ax] + [f"{part}.v_{i}.{a}" for a in ax]
        out += [f"a_ref.{a}" for a in ax]
        for j in range(self.k):
            out += [f"obstacle_{j}.p.{a}" for a in ax] + [f"obstacle_{j}.v.{a}" for a in ax]
            out += [f"obstacle_{j}.radius", f"obstacle_{j}.present"]
        return out + ["t"]

    def pack(self, p, v, p_d, v_d, a_ref, obs_p, obs_v, obs_r, obs_present, t) -> np.ndarray:
        """Build states (B, dim) from arrays with a leading batch axis.

        ``p, v, p_d, v_d``: (B, N, m); ``a_ref``: (B, m); ``obs_p, obs_v``: (B, K, m);
        ``obs_r, obs_present``: (B, K); ``t``: (B,).
        """
        B, n, m, k = np.shape(p)[0], self.n, self.m, self.k
        out = np.empty((B, self.dim))
        zs = 2 * n * m
        z = out[:, :zs].reshape(B, n, 2, m)          # views into out: filled in place
        z[:, :, 0], z[:, :, 1] = p, v
        zd = out[:, zs:2 * zs].reshape(B, n, 2, m)
        zd[:, :, 0], zd[:, :, 1] = p_d, v_d
        out[:, 2 * zs:2 * zs + m] = a_ref
        ob = out[:, 2 * zs + m:-1].reshape(B, k, 2 * m + 2)
        ob[:, :, :m], ob[:, :, m:2 * m] = obs_p, obs_v
        ob[:, :, 2 * m], ob[:, :, 2 * m + 1] = obs_r, obs_present
        out[:, -1] = t
        return out

    def unpack(self, state) -> dict[str, np.ndarray]:
        """Split validated states (B, dim) into named arrays (views where possible)."""
        n, m, k = self.n, self.m, self.k
        B = state.shape[0]
        zs = 2 * n * m
        z = state[:, :zs].reshape(B, n, 2, m)
        zd = state[:, zs:2 * zs].reshape(B, n, 2, m)
        a_ref = state[:, 2 * zs:2 * zs + m]
        ob = state[:, 2 * zs + m:-1].reshape(B, k, 2 * m + 2)
        return {
            "p": z[:, :, 0], "v": z[:, :, 1], "p_d": zd[:, :, 0], "v_d": zd[:, :, 1],
            "e": (z - zd), "a_ref": a_ref,
            "obs_p": ob[:, :, :m], "obs_v": ob[:, :, m:2 * m], "obs_r": ob[:, :, 2 * m],
            "obs_present": ob[:, :, 2 * m + 1] > 0.5, "t": state[:, -1],
        }

    def obstacle_radii(self, state) -> np.ndarray:
        """The obstacles' radii (B, K) of validated states (B, dim), a view (what ``unpack``'s
        ``"obs_r"`` is, without building the rest)."""
        at = 4 * self.n * self.m + self.m + 2 * self.m
        return state[:, at:at + self.k * (2 * self.m + 2):2 * self.m + 2]

    def validate(self, state) -> tuple[np.ndarray, bool]:
        """Return ``(states (B, dim), was_batched)``; raise on a wrong shape or non-finite entry."""
        try:
            arr = np.asarray(state, dtype=float)
        except (TypeError, ValueError):
            raise ArgumentTypeError(f"state must be an array of real numbers, got {type(state).__name__}") from None
        batched = arr.ndim == 2
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.dim:
            raise ShapeError(
                f"state must have shape ({self.dim},) or (B, {self.dim}) for N={self.n}, "
                f"m={self.m}, K={self.k}; got {arr.shape}"
            )
        arr = arr.reshape(-1, self.dim)
        if arr.shape[0] < 64:
            finite = np.isfinite(arr).all()
        else:   # a finite sum means every entry is finite (a NaN or inf makes it NaN or inf): one
            # pass, no temporaries; only a non-finite sum (or one that overflowed) looks entry by entry
            with np.errstate(over="ignore", invalid="ignore"):
                finite = np.isfinite(np.add.reduce(arr, axis=None)) or np.isfinite(arr).all()
        if not finite:
            b, i = np.argwhere(~np.isfinite(arr))[0]
            raise InvalidArgumentError(
                f"state contains {arr[b, i]} at entry {i} ({self.names()[i]})"
                + (f" of batch row {b}" if batched else "")
                + "; every entry must be finite"
            )
        if self.k and np.any(self.obstacle_radii(arr) <= 0):
            raise InvalidArgumentError("state has an obstacle radius <= 0; radii must be > 0")
        return arr, batched


def batch_mask(mask: np.ndarray, like: np.ndarray) -> np.ndarray:
    """A (B,) mask shaped to broadcast against an array with a leading batch axis."""
    return mask.reshape(mask.shape + (1,) * (np.ndim(like) - 1))

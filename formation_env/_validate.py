"""Small argument checks shared by the modules (raise, never assert)."""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidArgumentError, ShapeError


def positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    """Return ``value`` as float if it is finite and > 0 (or >= 0)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number, got {value!r}") from None
    ok = math.isfinite(x) and (x >= 0 if allow_zero else x > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidArgumentError(f"{name} must be finite and {bound}, got {value!r}")
    return x


def seed_value(name: str, seed):
    """``seed`` as an int >= 0, or None; anything else (negative, float, bool, str) refused."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidArgumentError(f"{name} must be None or an int >= 0, got {seed!r}")
    return int(seed)


def finite_array(name: str, value, *, shape: tuple | None = None, ndim: int | None = None):
    """Return ``value`` as a float64 array; check shape (``-1`` = any) and finiteness."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of real numbers, got {value!r}") from None
    if ndim is not None and arr.ndim != ndim:
        raise ShapeError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if shape is not None:
        if arr.ndim != len(shape) or any(s not in (-1, a) for s, a in zip(shape, arr.shape, strict=True)):
            want = "(" + ", ".join("any" if s == -1 else str(s) for s in shape) + ")"
            raise ShapeError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InvalidArgumentError(
            f"{name} must be finite; found {arr[tuple(bad)]} at index {tuple(int(b) for b in bad)}"
        )
    return arr


def frozen(arr: np.ndarray) -> np.ndarray:
    """A read-only copy, for arrays stored in frozen dataclasses."""
    out = np.array(arr, dtype=float, copy=True)
    out.setflags(write=False)
    return out

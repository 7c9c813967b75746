"""Small argument checks shared by the modules (raise, never assert).

Every check names the argument, shows the value and says what was expected, and raises one
of the package's errors (:mod:`formation_env.errors`). Nothing is converted silently: a
``bool`` or a ``str`` is not a number here even though Python's ``float()`` takes both.
"""

from __future__ import annotations

import math
import os
import reprlib

import numpy as np

from .errors import ArgumentTypeError, InvalidArgumentError, ShapeError

#: positions [m], velocities [m/s] and accelerations [m/s^2] of a task are below this in
#: magnitude; beyond it the squared costs summed over a horizon overflow float64 long before
#: anything physical happens, so such values are refused up front
MAX_MAGNITUDE = 1e6

REAL_TYPES = (int, float, np.integer, np.floating)


def real(name: str, value, *, finite: bool = True) -> float:
    """``value`` as a float: an int or float (numpy's too), not a bool, str, None or complex."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, REAL_TYPES):
        raise ArgumentTypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    x = float(value)
    if finite and not math.isfinite(x):
        raise InvalidArgumentError(f"{name} must be finite, got {value!r}")
    return x


def positive(name: str, value, *, allow_zero: bool = False) -> float:
    """Return ``value`` as float if it is a finite real number > 0 (or >= 0)."""
    x = real(name, value, finite=False)
    ok = math.isfinite(x) and (x >= 0 if allow_zero else x > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidArgumentError(f"{name} must be finite and {bound}, got {value!r}")
    return x


def at_most(name: str, value: float, bound: float, why: str) -> float:
    """``value`` if it is <= ``bound``; ``why`` says what the bound is for."""
    if value > bound:
        raise InvalidArgumentError(f"{name} must be <= {bound:g} ({why}), got {value!r}")
    return value


def integer(name: str, value, *, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int in [low, high]: an int (numpy's too), not a bool or a float."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ArgumentTypeError(f"{name} must be an int, got {value!r} ({type(value).__name__})")
    v = int(value)
    if (low is not None and v < low) or (high is not None and v > high):
        lo = "" if low is None else f">= {low}"
        hi = "" if high is None else f"<= {high:,}"
        raise InvalidArgumentError(f"{name} must be an int {' and '.join(x for x in (lo, hi) if x)}, got {v!r}")
    return v


def flag(name: str, value) -> bool:
    """``value`` if it is a bool (numpy's too); 0, 1, "yes" are refused, not read as truth."""
    if not isinstance(value, (bool, np.bool_)):
        raise ArgumentTypeError(f"{name} must be a bool (True or False), got {value!r}")
    return bool(value)


def text(name: str, value) -> str:
    """``value`` if it is a str."""
    if not isinstance(value, str):
        raise ArgumentTypeError(f"{name} must be a str, got {value!r} ({type(value).__name__})")
    return value


def real_range(name: str, value, *, low: float | None = None) -> tuple[float, float]:
    """A ``(low, high)`` pair of finite reals with low <= high (and >= ``low`` if given)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise ArgumentTypeError(f"{name} must be a (low, high) pair of numbers, got {value!r}")
    lo, hi = (real(f"{name}[{k}]", x) for k, x in enumerate(value))
    if lo > hi:
        raise InvalidArgumentError(f"{name} must be a (low, high) range with low <= high, got {value!r}")
    if low is not None and lo < low:
        raise InvalidArgumentError(f"{name} must lie in [{low:g}, inf), got {value!r}")
    return lo, hi


def seed_value(name: str, seed):
    """``seed`` as an int >= 0, or None; anything else (negative, float, bool, str) refused."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidArgumentError(f"{name} must be None or an int >= 0, got {seed!r}")
    return int(seed)


def real_array(name: str, value) -> np.ndarray:
    """``value`` as a float64 array of any shape; ragged nesting, strings, None, complex and bool
    entries are refused (none of them is a real number, though numpy would convert some)."""
    try:
        raw = np.asarray(value)
    except ValueError:  # ragged nesting
        raise ShapeError(f"{name} must be a rectangular array of real numbers, got {reprlib.repr(value)}") from None
    if raw.dtype.kind not in "iuf":
        what = {"b": "bool", "c": "complex", "U": "str", "S": "bytes"}.get(raw.dtype.kind, "non-numeric")
        raise ArgumentTypeError(f"{name} must be an array of real numbers, got {what} entries: "
                                f"{reprlib.repr(value)}")
    return raw.astype(np.float64, copy=False)


def finite_array(name: str, value, *, shape: tuple | None = None, ndim: int | None = None,
                 max_abs: float | None = None):
    """Return ``value`` as a float64 array (:func:`real_array`); check shape (``-1`` = any),
    finiteness and magnitude."""
    arr = real_array(name, value)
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
    if max_abs is not None and arr.size and np.abs(arr).max() > max_abs:
        raise InvalidArgumentError(f"{name} must be at most {max_abs:g} in magnitude (the package's scale is "
                                   f"metres and seconds), got {np.abs(arr).max():g}")
    return arr


def frozen(arr: np.ndarray) -> np.ndarray:
    """A read-only copy, for arrays stored in frozen dataclasses."""
    out = np.array(arr, dtype=float, copy=True)
    out.setflags(write=False)
    return out


def memory_bytes() -> int | None:
    """This machine's physical memory [bytes], or None where the OS does not say."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


def fits_in_memory(what: str, nbytes: float, hint: str) -> None:
    """Refuse, before allocating, work whose arrays need more than half this machine's memory."""
    total = memory_bytes()
    if total is not None and nbytes > total / 2:
        raise InvalidArgumentError(f"{what} needs {nbytes / 2**30:.1f} GiB of arrays, more than half of this "
                                   f"machine's {total / 2**30:.0f} GiB; {hint}")

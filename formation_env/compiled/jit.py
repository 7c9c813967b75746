"""numba's ``njit``, or the plain function where numba is missing (see the package docstring)."""

from __future__ import annotations

import hashlib
import os
import sys
import warnings
from pathlib import Path

from ..errors import InvalidArgumentError

try:
    import numba as _numba
except ImportError as exc:  # the array code runs instead; simulate says so once
    _numba = None
    UNAVAILABLE = (f"numba is not installed ({exc}); formation_env steps its array code instead, about "
                   "30x slower per episode. Install it with `pip install numba`.")
else:
    UNAVAILABLE = None

#: whether kernels run compiled (numba present and NUMBA_DISABLE_JIT unset)
JIT = _numba is not None and os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")


def _drop_stale_cache(here: Path = Path(__file__).parent) -> None:
    """Delete this package's cached kernels when any of its sources changed.

    numba checks a cached function against its own file only: a kernel calling one of another
    module (the episode loop calls the obstacle layer) would load stale machine code after
    that module alone changed (a ``git pull`` of an editable install). A digest of every
    source here, kept next to the cache, catches that.
    """
    digest = hashlib.sha256(b"".join(f.read_bytes() for f in sorted(here.glob("*.py")))).hexdigest()
    cache = here / "__pycache__"
    stamp = cache / "kernels.sha256"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return
        for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            f.unlink(missing_ok=True)                      # another process may be here too
        cache.mkdir(exist_ok=True)
        part = cache / f"kernels.sha256.{os.getpid()}"    # whole or absent: processes start together
        part.write_text(digest)
        os.replace(part, stamp)
    except OSError:  # a read-only install: numba caches elsewhere and checks what it can
        pass


if _numba is not None:
    _drop_stale_cache()


_warned_missing = False


def wanted(compiled: bool | None, *, warn: bool) -> bool:
    """Whether a caller asked ``compiled`` (True, False or None: where possible) runs a kernel.

    True insists: refused without numba, run as plain Python under ``NUMBA_DISABLE_JIT``. None
    takes the kernel where numba compiles it; without numba it says so once (``warn``) and
    declines. The caller has checked that a kernel exists for its law.
    """
    global _warned_missing
    if compiled is False:
        return False
    if UNAVAILABLE is not None:
        if compiled:
            raise InvalidArgumentError(f"compiled=True: {UNAVAILABLE}")
        if warn and not _warned_missing:
            warnings.warn(UNAVAILABLE, RuntimeWarning, stacklevel=4)
            _warned_missing = True
        return False
    return bool(compiled) or JIT          # NUMBA_DISABLE_JIT: the kernels would run as slow Python


def jit(fn=None, *, inline: bool = False):
    """``numba.njit(cache=True)`` of ``fn``, or ``fn`` itself without numba (same results).

    ``@jit(inline=True)``: numba inlines the function into its callers (``inline="always"``).
    A call between kernels passes every array by value and increfs and decrefs each one: for a
    function called once per batch row with a score of arrays, those calls cost more than its body.
    """
    if fn is None:
        return lambda f: jit(f, inline=inline)
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True, inline="always" if inline else "never")(fn)


_announced: set[str] = set()


def announce_compile(kernel) -> None:
    """Say once on stderr that ``kernel`` is about to be compiled, when no cache of it is on disk.

    Compiling the episode loop takes about half a minute the first time (a fresh clone, or after
    its sources changed); a user waiting that long is told why, once.
    """
    name = getattr(kernel, "__name__", "")
    if not JIT or name in _announced:
        return
    _announced.add(name)
    if getattr(kernel, "signatures", None):               # compiled already in this process
        return
    source = Path(kernel.py_func.__code__.co_filename)
    if not any((source.parent / "__pycache__").glob(f"{source.stem}.{name}-*.nbi")):
        print(f"formation_env: compiling the reference's kernels ({source.stem}.{name}) once, about a minute; "
              "numba caches them for later runs", file=sys.stderr)

"""The compiled reference's batched kernel of two checkouts, timed in one process, interleaved.

    .venv/bin/python benchmarks/ab_kernel.py OLD NEW [--steps 30 180] [--pairs 40] [--out FILE.txt]

``OLD`` and ``NEW`` are checkouts (``git worktree add /tmp/old <commit>``). Runs in separate
processes, alternated, still differ by ±5 % on these machines from one minute to the next
(``ab_episode.py``); here both kernels run in the same process on the same inputs, call after call,
so a slow minute hits both. Each checkout's ``formation_env/compiled`` (and ``errors.py``, all it
imports from the package) is copied into a package of its own name in a temporary folder, so the
two import side by side; numba compiles each there once. The inputs are those of
``reference_kernel_parts.py`` (``Formation-MovingObstacle-v0`` at B = 4,096 after ``--steps``
steps of the reference loop: after 30 no row has a task near, after 180 every row is in the
encounter), built with the checkout this script runs from. For each step count, ``--pairs`` pairs
of timings (each the best of five calls, one thread) give the median of the per-pair ratios
NEW / OLD, their range, and each kernel's median. Both kernels' outputs must be equal (else it
stops with a message): the A/B is of speed, not of results. Both checkouts' ``policy_rows`` must
take the same arguments (true since fd0ccdf). Not a test: an ad hoc comparison.
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from reference_kernel_parts import kernel_inputs
from report import emit


def stub_package(checkout: Path, name: str, into: Path) -> None:
    """``into/name``: ``checkout``'s compiled kernels and errors as a package of their own."""
    src = checkout / "formation_env"
    dest = into / name
    dest.mkdir()
    (dest / "__init__.py").write_text("")
    shutil.copytree(src / "compiled", dest / "compiled", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy2(src / "errors.py", dest / "errors.py")


def revision(checkout: Path) -> str:
    """``checkout``'s commit (and ``+`` if its kernels differ from it), or its path outside git."""
    run = lambda *a: subprocess.run(["git", "-C", str(checkout), *a], capture_output=True, text=True)  # noqa: E731
    head = run("rev-parse", "--short", "HEAD")
    if head.returncode:
        return str(checkout)
    dirty = run("status", "--porcelain", "--", "formation_env/compiled", "formation_env/errors.py").stdout.strip()
    return head.stdout.strip() + ("+" if dirty else "")


def compare(kernels: dict, steps: int, pairs: int) -> list[str]:
    """Interleaved timings of ``kernels`` (name -> policy_rows) on the inputs after ``steps`` steps."""
    _, arr, (_, gain, fs, ints, I, J), (N, m, K), (d, side_in, dp, dv), outs = kernel_inputs(steps)
    results = {}
    for name, kernel in kernels.items():                       # compile, and the outputs to compare
        got = [np.empty_like(o) for o in outs]
        kernel(arr, N, m, K, d, side_in, dp, dv, gain, fs, ints, I, J, *got)
        results[name] = got
    old, new = results.values()
    for a, b in zip(old, new, strict=True):
        if not np.array_equal(a, b):
            raise SystemExit(f"error: the two kernels' outputs differ after {steps} steps; this compares speed only")
    times = {name: [] for name in kernels}
    for _ in range(pairs):
        for name, kernel in kernels.items():
            best = np.inf
            for _ in range(5):                                # side_in is read only (side_out is new)
                t0 = time.perf_counter()
                kernel(arr, N, m, K, d, side_in, dp, dv, gain, fs, ints, I, J, *outs)
                best = min(best, time.perf_counter() - t0)
            times[name].append(best)
    t_old, t_new = (np.array(t) for t in times.values())
    ratio = t_new / t_old
    busy = int(results["new"][4].any(axis=(1, 2)).sum())
    return [f"| {steps} | {busy} | {1e3 * np.median(t_old):.2f} | {1e3 * np.median(t_new):.2f} | "
            f"{np.median(ratio):.3f} | {ratio.min():.3f} – {ratio.max():.3f} |"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--steps", type=int, nargs="+", default=[30, 180])
    ap.add_argument("--pairs", type=int, default=40)
    ap.add_argument("--out", help="also write the table here")
    args = ap.parse_args(argv)
    if args.pairs < 1:
        ap.error(f"--pairs must be at least 1, got {args.pairs}")
    for checkout in (args.old, args.new):
        if not (checkout / "formation_env" / "compiled" / "reference.py").is_file():
            ap.error(f"{checkout} has no formation_env/compiled/reference.py: pass checkouts of this repository")
    if not all(0 <= s <= 399 for s in args.steps):
        ap.error(f"--steps must each be 0 to 399 (the episode has 400 steps), got {args.steps}")
    with tempfile.TemporaryDirectory(prefix="ab_kernel_") as tmp:
        stub_package(args.old.resolve(), "fe_ab_old", Path(tmp))
        stub_package(args.new.resolve(), "fe_ab_new", Path(tmp))
        sys.path.insert(0, tmp)
        kernels = {name: importlib.import_module(f"fe_ab_{name}.compiled.reference").policy_rows
                   for name in ("old", "new")}
        lines = [f"old: {revision(args.old)}, new: {revision(args.new)}; B = 4096, Formation-MovingObstacle-v0, "
                 f"one thread; {args.pairs} interleaved pairs, each timing the best of 5 calls", "",
                 "| steps | rows with a task | old ms | new ms | new / old, median | range |",
                 "|---:|---:|---:|---:|---:|---:|"]
        for steps in args.steps:
            lines += compare(kernels, steps, args.pairs)
    text = "\n".join(lines)
    emit(text, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

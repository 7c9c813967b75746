"""Where the compiled reference's time goes, by function: Linux ``perf`` sampling its batched call.

    .venv/bin/python benchmarks/profile_kernel.py [--steps 30] [--seconds 8] [--out FILE.txt]

``reference_kernel_parts.py`` times the kernel with parts switched off; this samples the whole
kernel as it runs and names the function each sample lands in. numba's machine code has no
symbols ``perf`` can read, so the script compiles the kernels afresh (into a temporary cache:
a kernel loaded from the cache has no module to list) and writes their addresses to
``/tmp/perf-<pid>.map``, the map ``perf report`` reads for JIT code. The states are those of
``reference_kernel_parts.py`` (``Formation-MovingObstacle-v0``, B = 4,096, after ``--steps``
steps of the reference loop: 30, no task near; 180, the encounter). One thread, pinned to one
CPU, so that samples and time are one kernel's. Functions numba inlined into their callers
(``@jit(inline=True)``) count as their callers. Needs ``perf`` (``linux-tools``) and
permission to sample (``kernel.perf_event_paranoid`` at most 2); not a test.
"""

from __future__ import annotations

import os
import tempfile

os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="formation_env-profile-")   # before numba loads

import argparse
import atexit
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

from reference_kernel_parts import ID, B, kernel_inputs  # noqa: E402 - after the cache is set

from formation_env.compiled.reference import policy_rows
from formation_env.suite.evaluate import write_atomic

atexit.register(shutil.rmtree, os.environ["NUMBA_CACHE_DIR"], ignore_errors=True)   # the fresh compile's cache
HZ = 4999                                                                            # perf's sampling rate


def demangle(name: str) -> str:
    """``module.function`` of a numba symbol (``_ZN13formation_env8compiled10smooth_nsb5solveB4v1...``)."""
    if not name.startswith("_ZN"):
        return name
    parts, at = [], 3
    while at < len(name) and name[at].isdigit():
        digits = re.match(r"\d+", name[at:]).group()
        at += len(digits)
        parts.append(name[at:at + int(digits)])
        at += int(digits)
    return ".".join(parts[-2:]) if len(parts) >= 2 else name


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30, help="steps of the reference loop before the sampling")
    ap.add_argument("--seconds", type=float, default=8.0, help="how long perf samples")
    ap.add_argument("--out", help="also write the table here")
    args = ap.parse_args(argv)
    if not 0 <= args.steps <= 399:
        ap.error(f"--steps must be 0 to 399 (the episode has 400 steps), got {args.steps}")
    if not args.seconds > 0:
        ap.error(f"--seconds must be positive, got {args.seconds}")
    if shutil.which("perf") is None:
        print("profile_kernel.py: `perf` is not installed (apt install linux-tools-generic)", file=sys.stderr)
        return 2
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    _, arr, (T, gain, fs, ints, I, J), (N, m, K), (d, side_in, dp, dv), outs = kernel_inputs(args.steps)

    def call():
        policy_rows(arr, N, m, K, d, side_in, dp, dv, gain, fs, ints, I, J, *outs)

    call()                                                   # compiled now, in this process
    busy = int(outs[4].any(axis=(1, 2)).sum())
    library = next(iter(policy_rows.overloads.values())).library
    symbols = sorted((library.get_pointer_to_function(f.name), f.name)
                     for f in library._final_module.functions if not f.is_declaration)
    symbols = [(a, n) for a, n in symbols if a]
    perf_map = Path(f"/tmp/perf-{os.getpid()}.map")          # perf's map for JIT code
    with open(perf_map, "w") as fh:
        for k, (a, n) in enumerate(symbols):
            size = symbols[k + 1][0] - a if k + 1 < len(symbols) else 1 << 16
            fh.write(f"{a:x} {size:x} {n}\n")
    try:
        with tempfile.TemporaryDirectory() as tmp:
            data = Path(tmp) / "perf.data"
            rec = subprocess.Popen(["perf", "record", "-q", "-F", str(HZ), "-p", str(os.getpid()), "-o", str(data),
                                    "--", "sleep", str(args.seconds)], stdout=subprocess.DEVNULL,
                                   stderr=subprocess.PIPE)
            calls, t0 = 0, time.perf_counter()
            while rec.poll() is None:
                call()
                calls += 1
            elapsed = time.perf_counter() - t0
            if rec.returncode != 0:
                print(f"profile_kernel.py: perf record failed: {rec.stderr.read().decode().strip()}", file=sys.stderr)
                return 2
            report = subprocess.run(["perf", "report", "-i", str(data), "--no-children", "--sort", "symbol",
                                     "--stdio"], capture_output=True, text=True, check=True).stdout
    finally:
        perf_map.unlink(missing_ok=True)
    shares: dict[str, float] = {}
    for line in report.splitlines():
        hit = re.match(r"\s*([\d.]+)%\s+\[\.\]\s+(\S+)", line)
        if hit:
            name = demangle(hit.group(2))
            shares[name] = shares.get(name, 0.0) + float(hit.group(1))
    per_row = 1e6 * elapsed / max(calls, 1) / B
    lines = [f"B = {B}, {ID}, states after {args.steps} steps of the reference loop ({busy} rows with a task "
             f"in charge); one thread; {calls} calls of the batched kernel in {elapsed:.1f} s "
             f"({per_row:.2f} µs per row); perf samples at {HZ:,} Hz", "",
             "| function | share of samples | µs per row |", "|---|---:|---:|"]
    for name, share in sorted(shares.items(), key=lambda kv: -kv[1]):
        if share >= 0.5:
            lines.append(f"| `{name}` | {share:.1f} % | {per_row * share / 100:.2f} |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        write_atomic(Path(args.out), text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

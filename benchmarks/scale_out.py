"""Wall time of ``formation-env evaluate`` on each engine, and Ray's start-up cost (docs/scale-out.md).

    .venv/bin/python benchmarks/scale_out.py [--seeds 20] [--repeats 1] [--out benchmarks/scale_out.json]

Each configuration is a fresh ``formation-env evaluate --seeds K --no-figures`` subprocess on
every scenario and every argument-free policy (the default suite at K = 20), timed from start
to exit (interpreter, Ray start-up and summary included), into a new folder each time; the
rows of every configuration are checked equal (result fields) to the first one's. Ray's
start-up: ``ray.init(num_cpus=2)`` to its first finished task, and ``ray.shutdown()``, timed in
fresh subprocesses. Medians over ``--repeats``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from formation_env.suite.episode import result_fields
from formation_env.suite.evaluate import platform_info, read_rows

CONFIGS = {
    "local, 1 worker (in process)": [],
    "local, 2 workers": ["--workers", "2"],
    "ray, 1 CPU": ["--engine", "ray", "--workers", "1"],
    "ray, 2 CPUs": ["--engine", "ray", "--workers", "2"],
}

RAY_START = """
import time, ray
t0 = time.perf_counter()
ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
ray.get(ray.remote(lambda: 1).remote())
t1 = time.perf_counter()
ray.shutdown()
print(t1 - t0, time.perf_counter() - t1)
"""


def _key(r):
    return r["policy"], r["scenario"], r["seed"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", default="benchmarks/scale_out.json")
    args = ap.parse_args()
    exe = [sys.executable, "-m", "formation_env", "evaluate", "--seeds", str(args.seeds), "--no-figures"]
    walls: dict[str, list[float]] = {name: [] for name in CONFIGS}
    first = None
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for name, extra in CONFIGS.items():
                out = Path(tmp) / f"{rep}-{len(walls[name])}-{name.split(',')[0]}-{extra[-1] if extra else 1}"
                t0 = time.perf_counter()
                subprocess.run([*exe, "--out", str(out), *extra], check=True, stdout=subprocess.DEVNULL)
                walls[name].append(time.perf_counter() - t0)
                rows = sorted(read_rows(out / "episodes.jsonl"), key=_key)
                if first is None:
                    first = rows
                elif [result_fields(r) for r in rows] != [result_fields(r) for r in first]:
                    raise SystemExit(f"{name}: rows differ from the first configuration's")
                print(f"{name}: {walls[name][-1]:.1f} s ({len(rows)} episodes)", flush=True)
    starts, stops = [], []
    for _ in range(max(3, args.repeats)):
        a, b = subprocess.run([sys.executable, "-c", RAY_START], check=True, capture_output=True,
                              text=True).stdout.split()
        starts.append(float(a))
        stops.append(float(b))
    result = {
        "command": " ".join(["formation-env", "evaluate", "--seeds", str(args.seeds), "--no-figures"]),
        "episodes": len(first), "repeats": args.repeats, "platform": platform_info(),
        "wall_seconds_median": {k: float(np.median(v)) for k, v in walls.items()},
        "wall_seconds": walls,
        "ray_start_to_first_task_seconds_median": float(np.median(starts)),
        "ray_shutdown_seconds_median": float(np.median(stops)),
    }
    base = result["wall_seconds_median"]["local, 1 worker (in process)"]
    result["speedup_against_local_1"] = {k: base / v for k, v in result["wall_seconds_median"].items()}
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()

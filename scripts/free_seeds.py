"""Five training seeds each of IPPO and MAPPO on Formation-Free-v0, two runs at a time, resumable.

    .venv/bin/python scripts/free_seeds.py [--seeds 5] [--steps 10000000]

Each run is ``train.run`` with ``train/configs/ppo_free.json`` (IPPO: the shared actor and a
critic on local observations) or ``ppo_free_mappo.json`` (MAPPO: the critic on the global
state), ``--seed k`` and ``--total-steps``, into ``docs/rl/runs/seeds/<config>_s<k>``. A
finished run is skipped, an unfinished one resumed from its checkpoint, so the script can be
stopped and run again. ``scripts/free_stats.py`` reads the folders.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

CONFIGS = ("ppo_free", "ppo_free_mappo")
OUT = Path("docs/rl/runs/seeds")


def _command(config: str, seed: int, steps: int) -> list[str] | None:
    folder = OUT / f"{config}_s{seed}"
    meta = folder / "meta.json"
    if meta.exists() and json.loads(meta.read_text())["steps"] >= steps:
        return None
    resume = ["--resume"] if (folder / "config.json").exists() else []
    return [sys.executable, "-m", "train.run", "--config", f"train/configs/{config}.json", "--out", str(folder),
            "--seed", str(seed), "--total-steps", str(steps), "--no-progress", *resume]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=10_000_000)
    ap.add_argument("--jobs", type=int, default=2, help="runs at once (the machines have 2 cores)")
    args = ap.parse_args()
    todo = [c for s in range(args.seeds) for cfg in CONFIGS if (c := _command(cfg, s, args.steps))]
    print(f"free_seeds: {len(todo)} runs to make", file=sys.stderr)
    running: list[subprocess.Popen] = []
    failed = 0
    while todo or running:
        while todo and len(running) < args.jobs:
            cmd = todo.pop(0)
            print("free_seeds:", " ".join(cmd[2:]), file=sys.stderr)
            running.append(subprocess.Popen(cmd))
        done = running.pop(0)
        failed += done.wait() != 0
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())

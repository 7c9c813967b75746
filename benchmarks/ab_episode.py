"""Seconds per whole episode of the vector env driven by the reference controller: an A/B helper.

    PYTHONPATH=<checkout> .venv/bin/python benchmarks/ab_episode.py [--B 4096] [--episodes 3]

Times ``--episodes`` whole episodes of ``Formation-MovingObstacle-v0`` at B copies (reset with a
new seed, then every step to the episode's end: what the throughput benchmark's "whole
episodes" case times) after one warm-up step, and prints the median episode and the median
reset in seconds, with the checkout it imported. Run it from outside the repository with
``PYTHONPATH`` pointing at two checkouts in turn (``git worktree add /tmp/old <commit>``),
alternating, to compare two commits on the same machine within minutes of each other.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import gymnasium as gym

import formation_env as fe

ID = "Formation-MovingObstacle-v0"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--B", type=int, default=4096)
    ap.add_argument("--episodes", type=int, default=3)
    args = ap.parse_args()
    if args.B < 1 or args.episodes < 1:
        ap.error(f"--B and --episodes must be at least 1, got {args.B} and {args.episodes}")
    envs = gym.make_vec(ID, num_envs=args.B, vectorization_mode="vector_entry_point")
    scenario = fe.get_scenario(ID)
    policy, steps = fe.NashNSBBCPolicy(scenario), scenario.n_steps
    envs.step(policy(envs.reset(seed=10**6)[0]))            # load the kernels before timing
    episodes, resets = [], []
    for seed in range(args.episodes):
        t0 = time.perf_counter()
        obs, _ = envs.reset(seed=seed)
        t1 = time.perf_counter()
        for _ in range(steps):
            obs = envs.step(policy(obs))[0]
        episodes.append(time.perf_counter() - t0)
        resets.append(t1 - t0)
    print(f"{Path(fe.__file__).parent.parent} B={args.B}: episode {statistics.median(episodes):.3f} s, "
          f"reset {statistics.median(resets):.3f} s (median of {args.episodes}; "
          f"each: {', '.join(f'{t:.3f}' for t in episodes)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

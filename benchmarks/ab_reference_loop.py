"""Steps per second of the vector env driven by the reference controller: an A/B helper.

    PYTHONPATH=<checkout> .venv/bin/python benchmarks/ab_reference_loop.py B

Prints ``B median`` over five 1 s windows. Run it from outside the repository with
``PYTHONPATH`` pointing at two checkouts in turn (``git worktree add /tmp/old <commit>``),
alternating, to compare two commits on the same machine within minutes of each other.
"""

from __future__ import annotations

import sys
import time

import gymnasium as gym
import numpy as np

import formation_env as fe

ID = "Formation-MovingObstacle-v0"


def main() -> int:
    B = int(sys.argv[1]) if len(sys.argv) > 1 else 4096
    envs = gym.make_vec(ID, num_envs=B, vectorization_mode="vector_entry_point", reference_info=False)
    obs, _ = envs.reset(seed=0)
    policy = fe.NashNSBBCPolicy(fe.get_scenario(ID))
    rates = []
    for _ in range(5):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < 1.0:
            obs = envs.step(policy(obs))[0]
            n += B
        rates.append(n / (time.perf_counter() - t0))
    print(B, int(np.median(rates)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

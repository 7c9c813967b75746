"""The core's fused large-batch step against the route it replaced, in one process, interleaved.

    .venv/bin/python benchmarks/ab_fused_step.py [--B 4096] [--pairs 15] [--episodes 6] [--out FILE.txt]

The route before the fused step is still the core's fallback (the zero-order hold, then the
separate kernels and array code on demand): with :func:`formation_env.sim.fastpaths.advance`
replaced by one that declines, every step takes it. So the two can be timed in one process on
the same states, alternating, where this machine's slow minutes hit both alike (two processes
run one after the other were not comparable here). Two loops of ``Formation-MovingObstacle-v0``
at B rows, each with a paired ratio (fused time over the old route's) per pair: ``--pairs``
pairs of 0.5 s windows of random actions (the throughput benchmark's random case), and
``--episodes`` pairs of whole episodes of the reference loop (reset, then every step; the
benchmark's "whole episodes" case), each pair in an order that flips. Prints the medians and
ranges of the ratios; the outputs of the two routes are the same bits (``tests/test_fastpaths.py``).
Not a test: an ad hoc account of what the change bought.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
from report import emit

import formation_env as fe
from formation_env.sim import core as core_module
from formation_env.sim import fastpaths

ID = "Formation-MovingObstacle-v0"


def route(fused: bool) -> None:
    core_module.advance = fastpaths.advance if fused else (lambda *args, **kwargs: None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--B", type=int, default=4096)
    ap.add_argument("--pairs", type=int, default=15)
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--out", help="also write the lines here")
    args = ap.parse_args(argv)
    if args.B < 52 or args.pairs < 1 or args.episodes < 1:
        ap.error(f"--B must be at least 52 (the fused step takes batches of more than 512 vehicles), --pairs and "
                 f"--episodes at least 1; got {args.B}, {args.pairs}, {args.episodes}")
    B = args.B
    envs = gym.make_vec(ID, num_envs=B, vectorization_mode="vector_entry_point")
    scenario = fe.get_scenario(ID)
    policy, steps = fe.NashNSBBCPolicy(scenario), scenario.n_steps
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (B, 10, 2)).astype(np.float32) for _ in range(8)]
    envs.reset(seed=0)
    for fused in (True, False):                           # load every kernel of both routes
        route(fused)
        envs.step(pool[0])
        envs.step(policy(envs.reset(seed=1)[0]))

    def window() -> float:
        envs.reset(seed=0)
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < 0.5:
            envs.step(pool[n % len(pool)])
            n += 1
        return (time.perf_counter() - t0) / n            # seconds per step

    def episode(seed: int) -> float:
        obs, _ = envs.reset(seed=seed)
        t0 = time.perf_counter()
        for _ in range(steps):
            obs = envs.step(policy(obs))[0]
        return time.perf_counter() - t0

    def pairs(n, timed) -> list[float]:
        out = []
        for k in range(n):
            took = {}
            for fused in ((True, False) if k % 2 else (False, True)):
                route(fused)
                took[fused] = timed(k)
            out.append(took[True] / took[False])
        return out

    random = pairs(args.pairs, lambda k: window())
    whole = pairs(args.episodes, lambda k: episode(100 + k))
    route(True)
    lines = [f"B = {B}, {ID}; the fused step's time over the old route's, paired and interleaved in one process",
             f"random actions, {len(random)} pairs of 0.5 s windows: median {statistics.median(random):.3f} "
             f"({min(random):.3f}-{max(random):.3f}); as a rate {1 / statistics.median(random):.2f}x",
             f"reference loop, {len(whole)} pairs of whole episodes: median {statistics.median(whole):.3f} "
             f"({min(whole):.3f}-{max(whole):.3f}); as a rate {1 / statistics.median(whole):.2f}x"]
    emit("\n".join(lines), args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

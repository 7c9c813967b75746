"""The reference loop split across kernel threads against one thread, in lockstep: an A/B.

    .venv/bin/python benchmarks/ab_kernel_threads.py [--sizes 1024 4096] [--episodes 1] [--out FILE.txt]

Two identical loops (``Formation-MovingObstacle-v0``'s vector env driven by ``NashNSBBCPolicy``,
the same seed), one with ``kernel_threads=1`` for the env and the policy, one with the default
(every usable CPU, :mod:`formation_env.threads`), step by step in an order that flips every
step, over whole episodes: both see the same phase of the episode (the encounter with the
obstacle costs the controller several times what the rest does), and a slow second of the
machine hits both. Reported per B: each loop's env steps per second over the episodes, and the
median and quartiles of the per-step ratio (one thread's time over the default's). The two
loops' final states must be equal bit for bit (the split changes no arithmetic); the script
fails otherwise.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from report import emit

import formation_env as fe
from formation_env.threads import usable_cpus

ID = "Formation-MovingObstacle-v0"


def lockstep(B: int, episodes: int) -> dict:
    loops = {}
    for threads in (1, None):
        envs = gym.make_vec(ID, num_envs=B, vectorization_mode="vector_entry_point", kernel_threads=threads)
        obs, _ = envs.reset(seed=0)
        policy = fe.NashNSBBCPolicy(fe.get_scenario(ID))
        policy.kernel_threads = threads
        loops[threads] = [envs, policy, obs]
    steps = episodes * fe.get_scenario(ID).n_steps
    times = {1: np.empty(steps), None: np.empty(steps)}
    for k in range(steps):
        for threads in ((1, None) if k % 2 else (None, 1)):
            envs, policy, obs = loops[threads]
            t0 = time.perf_counter()
            loops[threads][2] = envs.step(policy(obs))[0]
            times[threads][k] = time.perf_counter() - t0
    if not np.array_equal(loops[1][2], loops[None][2]):
        raise SystemExit(f"B={B}: the split loop's states differ from one thread's")
    ratio = times[1] / times[None]
    return {"one": B * steps / times[1].sum(), "split": B * steps / times[None].sum(),
            "median": float(np.median(ratio)), "q1": float(np.percentile(ratio, 25)),
            "q3": float(np.percentile(ratio, 75))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096])
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--out", help="also write the table here")
    args = ap.parse_args(argv)
    if args.episodes < 1 or min(args.sizes) < 1:
        ap.error("--episodes and --sizes must be at least 1")
    lines = [f"{ID}, reference loop, {args.episodes} whole episode(s) per B, lockstep; default = "
             f"{usable_cpus()} kernel threads (every usable CPU)", "",
             "| B | one thread, steps/s | default, steps/s | per-step ratio, median (quartiles) |",
             "|---:|---:|---:|---:|"]
    for B in args.sizes:
        r = lockstep(B, args.episodes)
        spread = f"{r['median']:.2f}× ({r['q1']:.2f}–{r['q3']:.2f})"
        lines.append(f"| {B:,} | {r['one']:,.0f} | {r['split']:,.0f} | {spread} |")
        print(lines[-1], flush=True)
    lines.append("")
    lines.append("Final states of the two loops equal bit for bit at every B.")
    text = "\n".join(lines)
    emit(text, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

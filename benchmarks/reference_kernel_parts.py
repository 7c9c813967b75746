"""Where the compiled reference's time goes at B = 4,096: its batched call with parts switched off.

    .venv/bin/python benchmarks/reference_kernel_parts.py [--repeats 5] [--steps 30] [--out FILE.txt]

The states are those of the throughput benchmark's reference loop (``Formation-MovingObstacle-v0``,
the vector env driven by ``NashNSBBCPolicy``) after ``--steps`` steps: after 30 no row has a task
near; after 180 every row meets the obstacle (the encounter, the team QP at work). The
kernel (:func:`formation_env.compiled.reference.policy_rows`) is timed on them with the
controller's own settings, then with one part removed at a time: the vehicle pairs
(``vehicle_safety_distance`` off), the smooth layer (the Nash product only), everything (the
zero floor: the loop over rows, the copies of each row and the outputs), each on one thread; then
the full law split across the kernel threads (:func:`formation_env.threads.over_rows`, every
usable CPU), and the policy's whole call, ``policy(obs)``, with its default threads and with
``kernel_threads = 1``. The policy's calls get the states with the time advanced by one step each
call, as in a loop (a call repeating the last call's time takes the memory's slower path). Each
line is the median of ``repeats`` medians of 30 calls, run in turn so that a slow minute of the
machine hits every line; the per-row figure divides by B. Not a test: an ad hoc account of the
controller's cost.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from report import emit

import formation_env as fe
from formation_env.compiled.reference import policy_rows
from formation_env.threads import kernel_threads, over_rows

ID = "Formation-MovingObstacle-v0"
B = 4096


def kernel_inputs(steps: int):
    """The batched kernel's inputs after ``steps`` steps of the reference loop at B = 4,096:
    ``policy, states, settings (T, gain, fs, ints, I, J), (N, m, K), (d, side_in, dp, dv), outputs``."""
    envs = gym.make_vec(ID, num_envs=B, vectorization_mode="vector_entry_point")
    obs, _ = envs.reset(seed=0)
    policy = fe.NashNSBBCPolicy(fe.get_scenario(ID))
    for _ in range(steps):
        obs = envs.step(policy(obs))[0]
    arr = np.asarray(obs, float)
    settings = policy._kernel_settings()
    lay = policy.layout
    N, m, K = lay.n, lay.m, lay.k
    mem = policy._memory(arr[:, -1])
    d = np.ascontiguousarray(policy.params.safety_radius(lay.obstacle_radii(arr)), dtype=float)
    side_in = np.ascontiguousarray(mem["side_in"])
    dp, dv = np.ascontiguousarray(mem["dp"]), np.ascontiguousarray(mem["dv"])
    T = settings[0]
    outs = [np.empty((B, N, m)), np.empty((B, N, m)), np.empty((B, N), bool), np.empty((B, N), bool),
            np.empty((B, N, T), bool), np.empty_like(side_in), np.empty((B, m))]
    return policy, arr, settings, (N, m, K), (d, side_in, dp, dv), outs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=30, help="steps of the reference loop before the timing")
    ap.add_argument("--out", help="also write the table here")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats must be at least 1, got {args.repeats}")
    if not 0 <= args.steps <= 370:
        ap.error(f"--steps must be 0 to 370 (the episode has 400 steps, 30 more are timed), got {args.steps}")
    policy, arr, (T, gain, fs, ints, I, J), (N, m, K), (d, side_in, dp, dv), outs = kernel_inputs(args.steps)
    cases = {"the full law": (2, None), "no vehicle pairs": (2, -1.0), "Nash product only": (1, None),
             "zero floor (loop, row copies, outputs)": (0, None)}
    settings = {}
    for name, (mode, vdist) in cases.items():
        i2, f2 = ints.copy(), fs.copy()
        i2[0] = mode
        if vdist is not None:
            f2[8] = vdist
        settings[name] = (f2, i2)
        policy_rows(arr, N, m, K, d, side_in, dp, dv, gain, f2, i2, I, J, *outs)        # compiled or cached
    policy_rows(arr, N, m, K, d, side_in, dp, dv, gain, fs, ints, I, J, *outs)              # the full law's tasks
    busy = int(outs[4].any(axis=(1, 2)).sum())                     # rows with a task in charge
    def split(lo, hi, f2=fs, i2=ints):
        s = slice(lo, hi)
        policy_rows(arr[s], N, m, K, d[s], side_in[s], dp[s], dv[s], gain, f2, i2, I, J, *(o[s] for o in outs))

    threads = kernel_threads()
    calls = {name: (lambda f2=f2, i2=i2: policy_rows(arr, N, m, K, d, side_in, dp, dv, gain, f2, i2, I, J, *outs))
             for name, (f2, i2) in settings.items()}
    calls[f"the full law, split across {threads} kernel threads"] = lambda: over_rows(split, B)
    dt = policy.scenario.dt
    ahead = [arr.copy() for _ in range(30)]          # the next 30 steps' times: the memory steps on
    step = [0]

    def whole():
        step[0] += 1
        state = ahead[step[0] % 30]
        state[:, -1] = arr[:, -1] + step[0] * dt
        policy(state)

    def whole_one():
        policy.kernel_threads = 1
        try:
            whole()
        finally:
            policy.kernel_threads = None
    calls[f"`policy(obs)`: the kernel, the memory, checking the states ({threads} kernel threads)"] = whole
    calls["`policy(obs)` with `kernel_threads = 1`"] = whole_one
    times = {name: [] for name in calls}
    for _ in range(args.repeats):
        for name, call in calls.items():
            ts = []
            for _ in range(30):
                t0 = time.perf_counter()
                call()
                ts.append(time.perf_counter() - t0)
            times[name].append(np.median(ts))
    lines = [f"B = {B}, {ID}, states after {args.steps} steps of the reference loop ({busy} rows with a task in "
             f"charge); median of {args.repeats} medians of 30 calls", "", "| kernel | ms per call | µs per row |",
             "|---|---:|---:|"]
    for name in calls:
        t = float(np.median(times[name]))
        lines.append(f"| {name} | {1e3 * t:.2f} | {1e6 * t / B:.2f} |")
    text = "\n".join(lines)
    emit(text, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Environment steps per second of formation_env against its peers, measured side by side.

    python benchmarks/throughput.py [--repeats 9] [--seconds 0.5] [--sizes 1 64 1024 4096] [--json FILE]

Cases, all with 10 agents, interleaved and repeated (medians reported):

* formation_env PettingZoo env (one env) and vector env at each B, with random actions and
  with the reference controller computing every action (``Formation-MovingObstacle-v0``,
  one moving obstacle), with the options a user gets by default (``reference_info`` off
  unless asked for, so the reference runs once, in the loop); and at the largest B, random
  actions with ``reference_info=True`` (the reference's action computed for the infos);
* MPE2 ``simple_spread_v3`` and ``simple_formation_v1`` (N = 10, continuous actions), one env;
* VMAS ``navigation`` (n_agents = 10) on the CPU at each B;
* a plain numpy floor at the largest B: 10 double integrators per copy, a gain matmul and
  obstacle distances, nothing else.

Random actions are drawn before timing and cycled, so the sampler's speed is not measured.
Each case is timed next to the peers it is compared to, in an order that flips every repeat;
a ratio is the median over repeats of the two rates measured in the same repeat (the speed of
this kind of machine drifts by up to 2x over tens of seconds, which a ratio of medians taken
far apart in time does not cancel).
Needs the ``bench`` extra (vmas, mpe2) for the peers; missing peers are skipped.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
import tracemalloc
import warnings

import numpy as np

ID = "Formation-MovingObstacle-v0"
N = 10
POOL = 16  # pre-drawn random actions, cycled


def _timed(step, seconds: float) -> float:
    """Env steps per second of ``step()`` (which returns how many env steps it made)."""
    for _ in range(3):
        step()
    done, t0 = 0, time.perf_counter()
    while True:
        done += step()
        el = time.perf_counter() - t0
        if el >= seconds:
            return done / el


# ---------------------------------------------------------------- formation_env cases
def fe_parallel(reference: bool):
    import formation_env as fe

    env = fe.parallel_env(ID)                                  # the defaults a user gets
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.possible_agents} for _ in range(POOL)]
    policy = fe.NashNSBBCPolicy(env.scenario) if reference else None
    names = env.possible_agents
    idx = [int(a.split("_")[1]) for a in names]
    k = [0]

    def step():
        if not env.agents:
            env.reset()
        if policy is None:
            k[0] = (k[0] + 1) % POOL
            env.step(pool[k[0]])
        else:
            u = policy(env.state())
            env.step({a: u[i] for a, i in zip(names, idx, strict=True)})
        return 1

    return step


def fe_vector(B: int, reference: bool, reference_info: bool | None = None):
    import gymnasium as gym

    import formation_env as fe

    envs = gym.make_vec(ID, num_envs=B, vectorization_mode="vector_entry_point", reference_info=reference_info)
    obs, _ = envs.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (B, N, 2)).astype(np.float32) for _ in range(POOL)]
    policy = fe.NashNSBBCPolicy(fe.get_scenario(ID)) if reference else None
    box, k = [obs], [0]

    def step():
        if policy is None:
            k[0] = (k[0] + 1) % POOL
            envs.step(pool[k[0]])
        else:
            box[0] = envs.step(policy(box[0]))[0]
        return B

    return step


def numpy_floor(B: int):
    """The least a batched double-integrator step with a gain and obstacle distances costs."""
    import formation_env as fe

    K3 = fe.FormationGame(fe.triangle(4), 10.0).solve().gain_axis.reshape(N, N, 2)
    p, v = np.zeros((B, N, 2)), np.ones((B, N, 2))
    off = fe.triangle(4).offsets
    obs = np.array([[15.0, 0.3]])
    dt = 0.1

    def step():
        nonlocal p, v
        e = np.stack([p - off, v - 1.0], axis=2)                       # (B, N, 2, m)
        u = -np.einsum("ijs,bjsm->bim", K3, e, optimize=True)
        d = np.sqrt(((p[:, :, None] - obs) ** 2).sum(-1))                # obstacle distances
        u = np.where(d[..., :1] < 0.0, 0.0, u)
        p, v = p + dt * v + 0.5 * dt * dt * u, v + dt * u
        return B

    return step


# ---------------------------------------------------------------- peers
def mpe2_case(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mod = __import__(f"mpe2.{name}", fromlist=["parallel_env"])
        env = mod.parallel_env(N=N, max_cycles=10**9, continuous_actions=True)
        env.reset(seed=0)
    for a in env.possible_agents:
        env.action_space(a).seed(0)
    pool = [{a: env.action_space(a).sample() for a in env.possible_agents} for _ in range(POOL)]
    k = [0]

    def step():
        k[0] = (k[0] + 1) % POOL
        env.step(pool[k[0]])
        return 1

    return step


def vmas_case(B: int):
    import torch
    import vmas

    env = vmas.make_env("navigation", num_envs=B, device="cpu", continuous_actions=True, n_agents=N, seed=0)
    env.reset()
    g = torch.Generator().manual_seed(0)
    pool = [[torch.rand(B, 2, generator=g) * 2 - 1 for _ in range(N)] for _ in range(POOL)]
    k = [0]

    def step():
        k[0] = (k[0] + 1) % POOL
        env.step(pool[k[0]])
        return B

    return step


def peak_memory_mb(B: int, reference: bool) -> float:
    """Peak Python/numpy allocation [MB] of building and stepping the vector env (tracemalloc)."""
    tracemalloc.start()
    step = fe_vector(B, reference)
    for _ in range(10):
        step()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--seconds", type=float, default=0.5, help="timing window per case and repeat")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096])
    ap.add_argument("--json", default="benchmarks/throughput.json")
    args = ap.parse_args()
    from formation_env.progress import Progress

    # groups: each case with the peers it is compared to, timed next to each other in every
    # repeat, the peer between the two cases compared to it (the machine's speed drifts by up to
    # 2x over tens of seconds, so a ratio is taken within a repeat and its median over repeats
    # reported); the order flips every repeat
    sizes, top = args.sizes, max(args.sizes)
    groups = [{"formation_env PettingZoo, random": lambda: fe_parallel(False),
               "MPE2 simple_spread": lambda: mpe2_case("simple_spread_v3"),
               "formation_env PettingZoo, reference": lambda: fe_parallel(True),
               "MPE2 simple_formation": lambda: mpe2_case("simple_formation_v1")}]
    for B in sizes:
        group = {f"formation_env vector B={B}, random": lambda B=B: fe_vector(B, False),
                 f"VMAS navigation B={B}": lambda B=B: vmas_case(B),
                 f"formation_env vector B={B}, reference": lambda B=B: fe_vector(B, True)}
        if B == top:
            group[f"formation_env vector B={B}, random, reference_info=True"] = lambda B=B: fe_vector(B, False, True)
            group[f"numpy floor B={top}"] = lambda: numpy_floor(top)
        groups.append(group)
    steppers, skipped = [], []
    for group in groups:
        made = {}
        for name, make in group.items():
            try:
                made[name] = make()
            except ImportError as exc:
                skipped.append(f"{name} ({exc.name} missing; pip install -e '.[bench]')")
        steppers.append(made)
    names = [name for made in steppers for name in made]
    samples = {name: [] for name in names}
    with Progress(args.repeats * len(names), "measuring") as bar:
        for r in range(args.repeats):
            for made in steppers[::1 - 2 * (r % 2)]:
                for name, step in list(made.items())[::1 - 2 * (r % 2)]:
                    samples[name].append(_timed(step, args.seconds))
                    bar.update()
    med = {k: statistics.median(v) for k, v in samples.items()}
    memory = {f"vector B={max(args.sizes)}, {'reference' if r else 'random'}": peak_memory_mb(max(args.sizes), r)
              for r in (False, True)}

    def ratio(a, b):
        """Median over repeats of a's rate over b's, both timed in the same repeat."""
        if a not in samples or b not in samples:
            return None
        return statistics.median(x / y for x, y in zip(samples[a], samples[b], strict=True))

    def fmt(x):
        return "–" if x is None else f"{x:.1f}×"

    ratios, of_medians = {}, {}
    rows = ["| case | env steps/s (median) | min – max | vs MPE2 spread | vs VMAS same B | vs numpy floor |",
            "|---|---:|---:|---:|---:|---:|"]
    for name in names:
        lo, hi = min(samples[name]), max(samples[name])
        B = next((B for B in sizes if f"vector B={B}," in name), None)
        r = {"MPE2 simple_spread": ratio(name, "MPE2 simple_spread") if "PettingZoo" in name else None,
             "VMAS same B": ratio(name, f"VMAS navigation B={B}") if B else None,
             "numpy floor": ratio(name, f"numpy floor B={top}") if B == top else None}
        peers = {"MPE2 simple_spread": "MPE2 simple_spread", "VMAS same B": f"VMAS navigation B={B}",
                 "numpy floor": f"numpy floor B={top}"}
        if any(v is not None for v in r.values()):
            ratios[name] = {k: v for k, v in r.items() if v is not None}
            of_medians[name] = {k: med[name] / med[peers[k]] for k in ratios[name]}
        rows.append(f"| {name} | {med[name]:,.0f} | {lo:,.0f} – {hi:,.0f} | {fmt(r['MPE2 simple_spread'])} | "
                    f"{fmt(r['VMAS same B'])} | {fmt(r['numpy floor'])} |")
    print("\n".join(rows))
    print("\npeak memory (tracemalloc): " + ", ".join(f"{k}: {v:.0f} MB" for k, v in memory.items()))
    for s in skipped:
        print("skipped:", s)
    with open(args.json, "w") as fh:
        json.dump({"samples": samples, "median": med, "paired_ratio_median": ratios,
                   "ratio_of_medians": of_medians,
                   "peak_memory_mb": memory, "skipped": skipped,
                   "repeats": args.repeats, "seconds": args.seconds, "machine": platform.platform(),
                   "python": platform.python_version()}, fh, indent=2)
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()

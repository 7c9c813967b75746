"""Environment steps per second of formation_env against its peers, measured side by side.

    python benchmarks/throughput.py [--repeats 5] [--seconds 1.0] [--sizes 1 64 1024 4096] [--json FILE]

Cases, all with 10 agents, interleaved and repeated (medians reported):

* formation_env PettingZoo env (one env) and vector env at each B, with random actions and
  with the reference controller computing every action (``Formation-MovingObstacle-v0``,
  one moving obstacle; ``reference_info=False`` so the reference runs once, in the loop);
* MPE2 ``simple_spread_v3`` and ``simple_formation_v1`` (N = 10, continuous actions), one env;
* VMAS ``navigation`` (n_agents = 10) on the CPU at each B;
* a plain numpy floor at the largest B: 10 double integrators per copy, a gain matmul and
  obstacle distances, nothing else.

Random actions are drawn before timing and cycled, so the sampler's speed is not measured.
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

    env = fe.parallel_env(ID, reference_info=False)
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


def fe_vector(B: int, reference: bool):
    import gymnasium as gym

    import formation_env as fe

    envs = gym.make_vec(ID, num_envs=B, vectorization_mode="vector_entry_point", reference_info=False)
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
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.0, help="timing window per case and repeat")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096])
    ap.add_argument("--json", default="benchmarks/throughput.json")
    args = ap.parse_args()
    from formation_env.progress import Progress

    cases = {"formation_env PettingZoo, random": lambda: fe_parallel(False),
             "formation_env PettingZoo, reference": lambda: fe_parallel(True)}
    for B in args.sizes:
        cases[f"formation_env vector B={B}, random"] = lambda B=B: fe_vector(B, False)
        cases[f"formation_env vector B={B}, reference"] = lambda B=B: fe_vector(B, True)
    cases[f"numpy floor B={max(args.sizes)}"] = lambda: numpy_floor(max(args.sizes))
    peers = {"MPE2 simple_spread": lambda: mpe2_case("simple_spread_v3"),
             "MPE2 simple_formation": lambda: mpe2_case("simple_formation_v1")}
    for B in args.sizes:
        peers[f"VMAS navigation B={B}"] = lambda B=B: vmas_case(B)
    steppers, skipped = {}, []
    for name, make in {**cases, **peers}.items():
        try:
            steppers[name] = make()
        except ImportError as exc:
            skipped.append(f"{name} ({exc.name} missing; pip install -e '.[bench]')")
    samples = {name: [] for name in steppers}
    with Progress(args.repeats * len(steppers), "measuring") as bar:
        for _ in range(args.repeats):
            for name, step in steppers.items():  # interleaved: a slow spell hits every case
                samples[name].append(_timed(step, args.seconds))
                bar.update()
    med = {k: statistics.median(v) for k, v in samples.items()}
    memory = {f"vector B={max(args.sizes)}, {'reference' if r else 'random'}": peak_memory_mb(max(args.sizes), r)
              for r in (False, True)}

    def ratio(a, b):
        return f"{med[a] / med[b]:.1f}×" if a in med and b in med else "–"

    rows = ["| case | env steps/s (median) | min – max | vs MPE2 spread | vs VMAS same B | vs numpy floor |",
            "|---|---:|---:|---:|---:|---:|"]
    for name in steppers:
        lo, hi = min(samples[name]), max(samples[name])
        vm = next((f"VMAS navigation B={B}" for B in args.sizes if name.endswith(f"B={B}, random")
                   or name.endswith(f"B={B}, reference")), None)
        floor = f"numpy floor B={max(args.sizes)}"
        big = f"B={max(args.sizes)}," in name
        rows.append(f"| {name} | {med[name]:,.0f} | {lo:,.0f} – {hi:,.0f} | "
                    f"{ratio(name, 'MPE2 simple_spread') if 'PettingZoo' in name else '–'} | "
                    f"{ratio(name, vm) if vm else '–'} | {ratio(name, floor) if big else '–'} |")
    print("\n".join(rows))
    print("\npeak memory (tracemalloc): " + ", ".join(f"{k}: {v:.0f} MB" for k, v in memory.items()))
    for s in skipped:
        print("skipped:", s)
    with open(args.json, "w") as fh:
        json.dump({"samples": samples, "median": med, "peak_memory_mb": memory, "skipped": skipped,
                   "repeats": args.repeats, "seconds": args.seconds, "machine": platform.platform(),
                   "python": platform.python_version()}, fh, indent=2)
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()

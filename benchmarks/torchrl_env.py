"""TorchRL rollouts: the batched env of ``train.torchrl_env`` against TorchRL's PettingZoo route.

    .venv/bin/python benchmarks/torchrl_env.py [--envs 10] [--steps 400] [--repeats 5]

Random actions, ``--envs`` copies of ``Formation-MovingObstacle-v0`` for ``--steps`` steps: once as
:class:`train.torchrl_env.FormationTorchRLEnv` (one batch), once as TorchRL's ``SerialEnv`` of
``PettingZooWrapper(formation_env.parallel_env(...))`` (what BenchMARL builds for a PettingZoo
task: one copy at a time). The two alternate, ``--repeats`` times; printed: team steps (frames)
per second, median and range of the repeats, and the median of the per-repeat ratios.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

SID = "Formation-MovingObstacle-v0"


def batched(B: int):
    from train.torchrl_env import FormationTorchRLEnv

    env = FormationTorchRLEnv(SID, B)
    env.set_seed(0)
    return env


def pettingzoo(B: int):
    from torchrl.envs import PettingZooWrapper, SerialEnv
    from torchrl.envs.libs.pettingzoo import MarlGroupMapType

    import formation_env as fe

    def one():
        return PettingZooWrapper(env=fe.parallel_env(SID, reference_info=False), return_state=True,
                                 group_map=MarlGroupMapType.ALL_IN_ONE_GROUP)
    env = SerialEnv(B, one)
    env.set_seed(0)
    return env


def rate(env, B: int, steps: int) -> float:
    env.rollout(3, break_when_any_done=False)                  # warm
    t = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    return B * steps / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=10)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")
    envs = {"FormationTorchRLEnv (one batch)": batched(args.envs),
            "SerialEnv of PettingZooWrapper (one copy at a time)": pettingzoo(args.envs)}
    rates: dict[str, list[float]] = {k: [] for k in envs}
    for _ in range(args.repeats):
        for name, env in envs.items():
            rates[name].append(rate(env, args.envs, args.steps))
    print(f"{SID}, {args.envs} copies, {args.steps} steps of random actions, {args.repeats} alternated repeats\n")
    print("| env | frames/s, median (min – max) |\n|---|---:|")
    for name, r in rates.items():
        print(f"| {name} | {np.median(r):,.0f} ({min(r):,.0f} – {max(r):,.0f}) |")
    a, b = (np.array(r) for r in rates.values())
    print(f"\nratio, median of the per-repeat ratios: {np.median(a / b):.1f}×")


if __name__ == "__main__":
    main()

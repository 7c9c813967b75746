"""When in the episode the from-scratch PPO policies lose their Σ J_i to Nash on Formation-Free-v0.

    .venv/bin/python scripts/free_cost_time.py [--seeds 20] [--out docs/rl/free_cost_time.md]

On the held-out seeds of ``scripts/free_sanity.py`` (20,000 and up), the reference (the Nash
command) and the finished seeds of the configurations in ``CONFIGS``
(``docs/rl/runs/<config>_s<k>``), each run through the training adapter
(``train.adapters.FormationSB3VecEnv``, deterministic actions, as the held-out evaluation of
``train.run``). Every step's game cost (formation, tracking and control terms of all players,
the terminal cost in the last step) is summed over the windows of ``WINDOWS``: the table gives
each window's mean over the seeds, so a row sums to its Σ J_i.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

RUNS = Path("docs/rl/runs")
SCENARIO = "Formation-Free-v0"
FIRST_SEED = 20_000
CONFIGS = ("ppo_free_kl_raw_std1_lam99", "ppo_free_kl_raw_std1_lam99_60m", "ppo_free_kl_raw_std1_lam99_ep50",
           "ppo_free_kl_raw_std1_lam99_ep25", "ppo_free_kl_raw_std1_lam99_ep50_lin")
#: window edges [s]
WINDOWS = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 40.0)
TERMS = ("cost_formation", "cost_tracking", "cost_control")


def _cost_per_step(env, act) -> np.ndarray:
    """(T,) the team's game cost of each step, averaged over the copies (one episode each)."""
    obs = env.reset()
    live = np.ones(env.B, bool)
    out = []
    while live.any():
        obs, _, done, _ = env.step(act(obs))
        inf = env.step_infos
        out.append(float(np.where(live, sum(inf[k] for k in TERMS).sum(axis=1), 0.0).mean()))
        live &= ~done.reshape(env.B, -1)[:, 0]
    return np.array(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--out", default="docs/rl/free_cost_time.md")
    args = ap.parse_args()
    if args.seeds < 1:
        ap.error(f"--seeds must be at least 1, got {args.seeds}")
    import torch
    from stable_baselines3 import PPO

    import formation_env as fe
    from train.adapters import FormationSB3VecEnv
    from train.files import write_atomic
    from train.held_out import reference_actor

    torch.set_num_threads(1)
    seeds = list(range(FIRST_SEED, FIRST_SEED + args.seeds))
    sc = fe.get_scenario(SCENARIO)
    rows = {}
    for config in CONFIGS:
        for k in range(5):
            run = RUNS / f"{config}_s{k}"
            if not (run / "meta.json").exists():          # not finished
                continue
            meta = json.loads((run / "meta.json").read_text())
            env = FormationSB3VecEnv(SCENARIO, len(seeds), mode="shared", action_scale=meta["action_scale"],
                                     seed=0, reset_seeds=seeds)
            if "reference (Nash)" not in rows:
                rows["reference (Nash)"] = _cost_per_step(env, reference_actor(env))
            model = PPO.load(str(run / "model.zip"), device="cpu")
            rows[f"`{run.name}`"] = _cost_per_step(env, lambda o, m=model: m.predict(o, deterministic=True)[0])
    dt = sc.dt
    edges = [int(round(w / dt)) for w in WINDOWS]
    spans = [f"{a:g}–{b:g} s" for a, b in zip(WINDOWS[:-1], WINDOWS[1:], strict=True)]
    nash = rows["reference (Nash)"]
    lines = [f"`{SCENARIO}`, {args.seeds} held-out seeds ({seeds[0]}–{seeds[-1]}); made with "
             "`.venv/bin/python scripts/free_cost_time.py`. The team's game cost accrued in each window "
             "(mean over the seeds; the last step holds the terminal cost), and in brackets the excess over "
             "the reference's in that window.", "",
             "| policy | Σ J_i | " + " | ".join(spans) + " |", "|---|---:|" + "---:|" * len(spans)]
    for name, c in rows.items():
        cells = []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            part, base = c[lo:hi].sum(), nash[lo:hi].sum()
            cells.append(f"{part:.3g}" if c is nash else f"{part:.3g} ({part - base:+.3g})")
        lines.append(f"| {name} | {c.sum():.4g} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    write_atomic(Path(args.out), text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""IPPO against MAPPO on Formation-Free-v0 over training seeds, with the statistics a referee asks for.

    .venv/bin/python scripts/free_stats.py [--eval-seeds 20] [--out docs/rl/free_seeds.md]

Reads the runs of ``scripts/free_seeds.py`` (``docs/rl/runs/seeds/<config>_s<k>``) and the five
seeds of six Free sanity configurations (``docs/rl/runs/<config>_s<k>`` for ``ppo_free_kl``,
``ppo_free_kl_raw``, ``ppo_free_kl_raw_std1_lam99``, ``ppo_free_kl_raw_std1_lam99_ep50``,
``ppo_free_kl_raw_std1_lam99_ep50_lin`` and BC + PPO's ``ppo_free_bc``), scores every
final model, the reference and the ``zero`` floor on the same held-out episodes of the training
distribution (seeds 20,000 and up), and reports, per configuration:

* the IQM of the normalised cost ``Σ J_i(policy) / Σ J_i(reference)`` of each (training seed,
  episode) pair, with a 95 % stratified-bootstrap interval (rliable: runs resampled within each
  evaluation episode, 2,000 resamples);
* the paired difference ``Σ J_i(policy) - Σ J_i(reference)`` on the same episodes: its mean
  over the (training seed, episode) pairs with a bootstrap interval of the same kind, and the
  pairs of configurations in ``PAIRED`` (MAPPO minus IPPO, ...) paired by training seed and episode;
* the contact-free share and each run's own numbers, with the floors.

The learning curves of every run go to ``docs/img/rl_free_seeds.png``.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np

import formation_env as fe

RUNS = Path("docs/rl/runs/seeds")
SCENARIO = "Formation-Free-v0"
FIRST_SEED = 20_000
#: configuration -> (folder of its runs, name in the tables)
NAMES = {"ppo_free": (RUNS, "IPPO (critic on the local observation)"),
         "ppo_free_mappo": (RUNS, "MAPPO (critic on the state in the team's frame)"),
         "ppo_free_kl": (Path("docs/rl/runs"),
                         "IPPO, KL-stopped epochs (`ppo_free_kl.json`: n_steps 128, target_kl 0.01)"),
         # last: its bootstrap draws come after the others', whose intervals stay as they were
         "ppo_free_kl_raw": (Path("docs/rl/runs"),
                             "IPPO, KL-stopped, no VecNormalize (`ppo_free_kl_raw.json`: raw inputs and rewards)"),
         "ppo_free_kl_raw_std1_lam99": (Path("docs/rl/runs"),
                                        "IPPO, KL-stopped, no VecNormalize, wider exploration, longer GAE "
                                        "(`ppo_free_kl_raw_std1_lam99.json`: log_std_init −1, gae_lambda 0.99)"),
         "ppo_free_kl_raw_std1_lam99_ep50": (Path("docs/rl/runs"),
                                             "IPPO, as the last, training episodes cut at 5 s "
                                             "(`ppo_free_kl_raw_std1_lam99_ep50.json`: episode_steps 50)"),
         "ppo_free_kl_raw_std1_lam99_ep50_lin": (Path("docs/rl/runs"),
                                                 "IPPO, as the last, learning rate decayed linearly to 0 "
                                                 "(`ppo_free_kl_raw_std1_lam99_ep50_lin.json`: lin_0.0003)"),
         "ppo_free_bc": (Path("docs/rl/runs"), "BC + critic warm-up, then PPO (`ppo_free_bc.json`)")}
#: configuration -> (the one it is compared with, paired, after its own rows; the line's label)
PAIRED = {"ppo_free_mappo": ("ppo_free", "MAPPO − IPPO"),
          "ppo_free_kl_raw": ("ppo_free_kl", "Without VecNormalize − with it (`ppo_free_kl_raw` − `ppo_free_kl`)"),
          "ppo_free_kl_raw_std1_lam99": ("ppo_free_kl_raw", "Wider exploration and longer GAE − neither "
                                                            "(`ppo_free_kl_raw_std1_lam99` − `ppo_free_kl_raw`)"),
          "ppo_free_kl_raw_std1_lam99_ep50": ("ppo_free_kl_raw_std1_lam99", "Training episodes cut at 5 s − whole "
                                              "(`ppo_free_kl_raw_std1_lam99_ep50` − `ppo_free_kl_raw_std1_lam99`)"),
          "ppo_free_kl_raw_std1_lam99_ep50_lin": ("ppo_free_kl_raw_std1_lam99_ep50", "Learning rate decayed − constant "
                                                  "(`ppo_free_kl_raw_std1_lam99_ep50_lin` − "
                                                  "`ppo_free_kl_raw_std1_lam99_ep50`)")}
FIGURE = Path("docs/img/rl_free_seeds.png")


PLAYERS: dict = {}   # policy name -> mean J_i per player over its episodes (the per-player table)


def _episodes(policies, seeds, name: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    res = fe.simulate_batch(SCENARIO, policies, seeds)
    costs = np.array([r.player_costs.sum() for r in res])
    free = np.array([fe.contact_free(r.metrics) for r in res])
    if name is not None:
        PLAYERS.setdefault(name, []).append(np.mean([r.player_costs for r in res], axis=0))
    return costs, free


def _player_table(leader: int) -> list[str]:
    names = list(PLAYERS)
    means = {n: np.mean(PLAYERS[n], axis=0) for n in names}
    n_players = len(next(iter(means.values())))
    out = ["| player | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for i in range(n_players):
        out.append(f"| {i}{' (leader)' if i == leader else ''} | "
                   + " | ".join(f"{means[n][i]:.4g}" for n in names) + " |")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--eval-seeds", type=int, default=20)
    ap.add_argument("--out", default="docs/rl/free_seeds.md")
    args = ap.parse_args()
    from rliable import metrics

    from train.curves import plot, read_run
    from train.files import write_atomic
    from train.policies import TrainedPolicy
    from train.stats import REPS, stratified_interval

    np.random.seed(0)  # noqa: NPY002 - rliable draws its bootstrap from numpy's global generator
    sc = fe.get_scenario(SCENARIO)
    seeds = list(range(FIRST_SEED, FIRST_SEED + args.eval_seeds))
    ref, ref_free = _episodes([fe.make_policy(sc.reference_policy, sc) for _ in seeds], seeds, "reference")
    zero, zero_free = _episodes([fe.make_policy("zero", sc) for _ in seeds], seeds, "zero")
    table = ["| policy | training seeds | steps per run | IQM of Σ J_i / reference's [95 % CI] | "
             "Σ J_i − reference's, paired: mean [95 % CI] | contact-free | each run's mean Σ J_i |",
             "|---|---:|---:|---:|---:|---:|---|",
             f"| reference (`{sc.reference_policy}`) | – | – | 1 | 0 | {ref_free.mean():.0%} | {ref.mean():.4g} |",
             f"| `zero` (floor) | – | – | {metrics.aggregate_iqm(zero[None] / ref):.3g} | "
             f"{(zero - ref).mean():+.4g} | {zero_free.mean():.0%} | {zero.mean():.4g} |"]
    costs, folders, paired = {}, [], []
    for config, (folder, name) in NAMES.items():
        # exactly <config>_s<k>: ppo_free_kl_raw_s* would also match ppo_free_kl_raw_std1_lam99_s0
        runs = sorted((p for p in folder.glob(f"{config}_s*") if re.fullmatch(rf"{re.escape(config)}_s\d+", p.name)),
                      key=lambda p: int(p.name.rsplit("_s", 1)[1]))
        runs = [r for r in runs if (r / "meta.json").exists()]
        if not runs:
            continue
        folders += runs
        per = [_episodes([TrainedPolicy(sc, r / "model.zip") for _ in seeds], seeds, name.split(" (")[0])
               for r in runs]
        c = np.array([x[0] for x in per])                                 # (runs, episodes)
        free = np.array([x[1] for x in per])
        costs[config] = c
        iqm = stratified_interval(c / ref, metrics.aggregate_iqm)
        diff = stratified_interval(c - ref, np.mean)
        steps = json.loads((runs[0] / "meta.json").read_text())["steps"]
        table.append(f"| {name} | {len(runs)} | {steps:,} | {iqm[0]:.3g} [{iqm[1]:.3g}, {iqm[2]:.3g}] | "
                     f"{diff[0]:+.4g} [{diff[1]:+.4g}, {diff[2]:+.4g}] | {free.mean():.0%} | "
                     + ", ".join(f"{x:.4g}" for x in c.mean(axis=1)) + " |")
        base, label = PAIRED.get(config, (None, ""))
        if base in costs:                          # drawn before any later group's resamples
            a, b = costs[base], c
            k = min(len(a), len(b))
            d = stratified_interval(b[:k] - a[:k], np.mean)
            paired += ["", f"{label}, paired by training seed (0–{k - 1}) and episode: {d[0]:+.4g} "
                       f"[{d[1]:+.4g}, {d[2]:+.4g}] in Σ J_i."]
    lines = [f"`{SCENARIO}`, {args.eval_seeds} held-out episodes ({FIRST_SEED}–{FIRST_SEED + args.eval_seeds - 1}) "
             "of the training distribution, every policy on the same episodes; intervals are 95 % "
             f"stratified-bootstrap intervals over (training seed, episode), {REPS} resamples, runs "
             "resampled within each episode (rliable; `scripts/free_stats.py`).", "", *table]
    lines += paired
    lines += ["", "Each player's mean J_i (learned policies: over their training seeds and the episodes):", "",
              *_player_table(sc.formation.leader)]
    text = "\n".join(lines) + "\n"
    write_atomic(Path(args.out), text)
    if folders:
        plot([read_run(r) for r in folders], FIGURE, group=lambda name: name.rsplit("_s", 1)[0])
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

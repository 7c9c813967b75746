"""The sanity benchmark of the action units: PPO on Formation-Free-v0 against the Nash controller.

    .venv/bin/python scripts/free_sanity.py [--seeds 20] [--out docs/rl/free_sanity.md]

Reads the committed runs in ``docs/rl/runs/ppo_free*`` (made by ``train.run`` with the
configs ``train/configs/ppo_free*.json``), scores each final model, its untrained start,
the reference (``nash-nsb-all``, which on Free is the Nash controller: nothing to avoid) and
the ``zero`` floor on the same held-out seeds of the training distribution (the scenario
unperturbed, seeds 20,000 and up: none of them trained or evaluated during training), and
writes the table (paired ratios to the reference, seed by seed) and the learning curves of
seed 0 of a few configurations (``FIGURE_RUNS``; ``docs/img/rl_free_sanity.png``, from each
run's ``eval.csv``).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

import formation_env as fe

RUNS = Path("docs/rl/runs")
SCENARIO = "Formation-Free-v0"
FIRST_SEED = 20_000
FIGURE = Path("docs/img/rl_free_sanity.png")
#: the runs the figure draws (seed 0 of one configuration per step of docs/rl.md's story; the
#: table has them all): more lines than matplotlib's ten colours would not be readable
FIGURE_RUNS = ("ppo_free_umax_s0", "ppo_free_s0", "ppo_free_bc_s0", "ppo_free_kl_s0", "ppo_free_kl_raw_s0",
               "ppo_free_kl_raw_std2_s0", "ppo_free_kl_raw_std1_s0",
               "ppo_free_kl_raw_std1_lam99_60m_s0",   # its first 30 M samples are ppo_free_kl_raw_std1_lam99_s0
               "ppo_free_kl_raw_std1_lam99_ep50_s0")


def _costs(policies: list, seeds: list[int]) -> dict:
    """Σ J_i, control effort and final formation error of each seed's episode, one policy per
    seed (trained models are called row by row)."""
    res = fe.simulate_batch(SCENARIO, policies, seeds)
    return {"cost": np.array([r.player_costs.sum() for r in res]),
            "effort": np.array([r.metrics["control_effort"] for r in res]),
            "final": np.array([r.metrics["formation_error_final"] for r in res])}


def _row(name: str, what: str, out: dict, ref: dict, steps: str, wall: str) -> str:
    r = out["cost"] / ref["cost"]
    return (f"| {name} | {what} | {steps} | {wall} | {out['cost'].mean():.4g} | {np.median(r):.3f} "
            f"({r.min():.3f} – {r.max():.3f}) | {out['effort'].mean():.3g} | {out['final'].mean():.3g} |")


def _eval_rows(folder: Path) -> list[dict]:
    with (folder / "eval.csv").open() as fh:
        return list(csv.DictReader(fh))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--out", default="docs/rl/free_sanity.md")
    args = ap.parse_args()
    from train.curves import plot, read_run
    from train.files import write_atomic
    from train.policies import TrainedPolicy

    sc = fe.get_scenario(SCENARIO)
    seeds = list(range(FIRST_SEED, FIRST_SEED + args.seeds))
    ref = _costs([fe.make_policy(sc.reference_policy, sc) for _ in seeds], seeds)
    zero = _costs([fe.make_policy("zero", sc) for _ in seeds], seeds)
    lines = ["| policy | what | PPO steps (vehicle samples) | wall time | Σ J_i (mean) | "
             "Σ J_i / reference's, per seed: median (min – max) | control effort (mean) | "
             "formation error at the end [m] (mean) |",
             "|---|---|---:|---:|---:|---:|---:|---:|",
             _row("reference", f"`{sc.reference_policy}` (the Nash command: nothing to avoid)", ref, ref, "–", "–"),
             _row("zero", "no acceleration (floor)", zero, ref, "–", "–")]
    runs = sorted(p for p in RUNS.glob("ppo_free*") if (p / "meta.json").exists())
    for run in runs:
        cfg = json.loads((run / "config.json").read_text())
        meta = json.loads((run / "meta.json").read_text())
        evals = _eval_rows(run)
        what = (f"`{Path(run).name}`: seed {cfg['seed']}, unit {meta['action_scale']:.4g} m/s²"
                + (f", BC {cfg['bc_samples']} samples + critic warm-up" if cfg["bc_samples"] else ""))
        wall = f"{float(evals[-1]['wall_seconds']) / 60:.1f} min"
        trained = _costs([TrainedPolicy(sc, run / "model.zip") for _ in seeds], seeds)
        lines.append(_row(f"{run.name}", what, trained, ref, f"{meta['steps']:,}", wall))
        start = run / "untrained" / "model.zip"
        if start.exists() and not cfg["bc_samples"]:
            lines.append(_row(f"{run.name}, untrained", "the same policy before its first update (floor)",
                              _costs([TrainedPolicy(sc, start) for _ in seeds], seeds), ref, "0", "–"))
    head = (f"`{SCENARIO}`, {args.seeds} held-out seeds ({FIRST_SEED}–{FIRST_SEED + args.seeds - 1}), the "
            f"training distribution; every policy on the same seeds (`scripts/free_sanity.py`).\n\n")
    text = head + "\n".join(lines) + "\n"
    write_atomic(Path(args.out), text)
    plot([read_run(RUNS / name) for name in FIGURE_RUNS], FIGURE)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The issue's goal on obstacles: a team residual trained over several seeds against the reference.

    .venv/bin/python scripts/residual_team.py [--runs docs/rl/runs/residual] [--eval-seeds 20]
                                              [--out docs/rl/residual.md]

Each run folder under ``--runs`` (``train.run`` in ``residual`` mode, one per training seed, as
``train.tune_grid`` writes them) is scored on the same held-out episodes of its training
distribution (seeds 20,000 and up, the scenario as registered, as the deviators of
``scripts/exploitability_obstacles.py``): its final model, its untrained residual (the policy it
started from), the reference it corrects, and the floors ``zero`` and ``nash`` (no avoidance).
Every policy meets the same episodes, so each comparison is paired by episode. Writes the
tables to ``--out`` and prints them; the learning curves are ``train.curves``'s.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import formation_env as fe

RUNS = Path("docs/rl/runs/residual")
FIRST_SEED = 20_000
FLOORS = ("zero", "nash")


def score(scenario, make, seeds) -> dict:
    """Per-episode team cost Σ J_i, per-player J_i and contact-freedom of the policies ``make()`` builds."""
    rows = fe.simulate_batch(scenario, [make() for _ in seeds], seeds)
    return {"total": np.array([r.player_costs.sum() for r in rows]),
            "players": np.stack([r.player_costs for r in rows]),
            "free": np.array([fe.contact_free(r.metrics) for r in rows])}


def _iqm_ratio(runs: np.ndarray, ref: np.ndarray):
    """IQM of Σ J_i / the reference's over (training seed, episode), rliable's stratified interval."""
    from rliable.metrics import aggregate_iqm

    from train.stats import stratified_interval

    return stratified_interval(runs / ref[None], aggregate_iqm)


def report(runs_dir: Path, n_episodes: int) -> str:
    from train.policies import TrainedPolicy
    from train.stats import episode_interval, stratified_interval

    folders = sorted(p for p in runs_dir.glob("*") if (p / "meta.json").exists())
    if not folders:
        raise SystemExit(f"no finished run folder (with meta.json) under {runs_dir}")
    metas = [json.loads((f / "meta.json").read_text()) for f in folders]
    names = {m["scenario"] for m in metas} | {m["reference"] for m in metas}
    if len({m["scenario"] for m in metas}) != 1 or len({m["reference"] for m in metas}) != 1:
        raise SystemExit(f"the runs under {runs_dir} mix scenarios or references: {sorted(names)}")
    sc = fe.get_scenario(metas[0]["scenario"])
    seeds = list(range(FIRST_SEED, FIRST_SEED + n_episodes))
    ref = score(sc, lambda: fe.make_policy(metas[0]["reference"], sc), seeds)
    floors = {name: score(sc, lambda name=name: fe.make_policy(name, sc), seeds) for name in FLOORS}
    learned, untrained = [], []
    for f in folders:
        learned.append(score(sc, lambda f=f: TrainedPolicy(sc, f / "model.zip"), seeds))
        untrained.append(score(sc, lambda f=f: TrainedPolicy(sc, f / "untrained" / "model.zip"), seeds))

    out = [f"{len(folders)} training seeds of `{folders[0].name.rsplit('-seed', 1)[0]}` on `{sc.id}`; "
           f"{n_episodes} held-out episodes (seeds {FIRST_SEED}–{FIRST_SEED + n_episodes - 1}, the scenario as "
           f"registered), the same for every policy (`scripts/residual_team.py --eval-seeds {n_episodes}`).", "",
           "Per run: Σ J_i of the final model and of the residual it started from, against the reference on the "
           "same episodes (difference: learned − reference, 95 % percentile-bootstrap interval over the episodes).",
           "", "| run | PPO steps | wall [min] | Σ J_i untrained | Σ J_i learned | learned − reference [95 % CI] "
           "| contact-free |", "|---|---:|---:|---:|---:|---:|---:|"]
    for f, meta, got, start in zip(folders, metas, learned, untrained, strict=True):
        m, lo, hi = episode_interval(got["total"] - ref["total"])
        wall = _wall_minutes(f)
        out.append(f"| `{f.name}` | {meta['steps']:,} | {wall} | {start['total'].mean():.4g} | "
                   f"{got['total'].mean():.4g} | {m:+.3g} [{lo:+.3g}, {hi:+.3g}] | {got['free'].mean():.0%} |")

    np.random.seed(0)  # noqa: NPY002 - rliable draws its bootstrap from numpy's global generator
    L = np.stack([g["total"] for g in learned])                      # (training seeds, episodes)
    U = np.stack([g["total"] for g in untrained])
    out += ["", "Pooled: IQM of Σ J_i / the reference's on each episode, with rliable's 95 % stratified-bootstrap "
            "interval over (training seed, episode) (runs resampled within each episode); the paired difference "
            "Σ J_i − the reference's, its mean with two 95 % intervals, over the training seeds (stratified, the "
            "episodes held fixed) and over the episodes (each episode's difference averaged over the seeds, "
            "episodes resampled). Floors: one policy, no training seeds.", "",
            "| policy | training seeds | Σ J_i (mean) | IQM Σ J_i / reference's [95 % CI] | Σ J_i − reference's: mean "
            "[95 % CI over seeds] | [95 % CI over episodes] | contact-free |", "|---|---:|---:|---:|---:|---:|---:|",
            f"| reference (`{metas[0]['reference']}`) | – | {ref['total'].mean():.4g} | 1 | 0 | – | "
            f"{ref['free'].mean():.0%} |"]
    for name in FLOORS:
        fl = floors[name]
        # coasting on the leader's straight path costs almost nothing until the obstacles: the floors
        # lose by their contacts (priced in the training reward), not by Σ J_i, so no ratio is shown
        out.append(f"| `{name}` (floor) | – | {fl['total'].mean():.4g} | – | – | – | {fl['free'].mean():.0%} |")
    for label, M, share in (("untrained residual", U, np.mean([u["free"].mean() for u in untrained])),
                            ("learned residual", L, np.mean([g["free"].mean() for g in learned]))):
        q, q_lo, q_hi = _iqm_ratio(M, ref["total"])
        d, d_lo, d_hi = stratified_interval(M - ref["total"][None], np.mean)
        _, e_lo, e_hi = episode_interval((M - ref["total"][None]).mean(axis=0))
        out.append(f"| {label} | {len(M)} | {M.mean():.4g} | {q:.4g} [{q_lo:.4g}, {q_hi:.4g}] | "
                   f"{d:+.3g} [{d_lo:+.3g}, {d_hi:+.3g}] | [{e_lo:+.3g}, {e_hi:+.3g}] | {share:.0%} |")

    f = sc.formation
    P = np.stack([g["players"] for g in learned]).mean(axis=0)        # (episodes, players), seeds averaged
    out += ["", "Per player: mean J_i over the episodes (the learned residual's averaged over the training seeds "
            "first), and the paired difference learned − reference with its 95 % interval over the episodes.", "",
            "| player | neighbours | reference | learned residual | learned − reference [95 % CI] |",
            "|---|---:|---:|---:|---:|"]
    for i in range(f.n_vehicles):
        m, lo, hi = episode_interval(P[:, i] - ref["players"][:, i])
        out.append(f"| {i}{' (leader)' if i == f.leader else ''} | {len(f.neighbours(i))} | "
                   f"{ref['players'][:, i].mean():.4g} | {P[:, i].mean():.4g} | {m:+.3g} [{lo:+.3g}, {hi:+.3g}] |")
    return "\n".join(out) + "\n"


def _wall_minutes(folder: Path) -> str:
    from train.curves import read_run

    wall = read_run(folder)["wall_seconds"]
    return f"{wall[-1] / 60:.1f}" if wall is not None and wall.size else "–"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default=str(RUNS), help="folder of the residual run folders")
    ap.add_argument("--eval-seeds", type=int, default=20, help="held-out episodes")
    ap.add_argument("--out", default="docs/rl/residual.md")
    args = ap.parse_args()
    from train.files import write_atomic

    body = report(Path(args.runs), args.eval_seeds)
    write_atomic(Path(args.out), body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

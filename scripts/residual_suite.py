"""The team residual on every suite scenario, against the reference it corrects; duplicated scenarios counted once.

    .venv/bin/python scripts/residual_suite.py [--runs docs/rl/runs/residual] [--seeds 20] [--workers 2]
                                               [--scenarios ID ...] [--suite docs/rl/suite_residual]
                                               [--out docs/rl/residual_suite.md]

Runs (or resumes) the evaluation suite (``formation_env.suite.evaluate``: the suite's
perturbation, seeds 20,000 and up, every registered scenario) for the reference the residuals
correct (``nash-nsb-all``), the floors ``zero`` and ``nash``, and each training seed's final
and untrained residual (``sb3:<run>/model.zip``, ``sb3:<run>/untrained/model.zip``); its rows
go to ``--suite``. Then it writes ``--out``:

* scenarios whose rows are equal for every policy and seed (the three static-obstacle IDs:
  every policy here avoids with every vehicle, so only the reference those IDs register
  differs) are one scenario, counted once;
* per scenario: the paired difference Σ J_i − the reference's, its mean over (training seed,
  episode) with rliable's 95 % stratified-bootstrap interval (runs resampled within each
  episode), the contact-free shares, and whether the scenario lies inside the training
  distribution as registered (``train.distribution``; under the suite's perturbation none does);
* pooled over the distinct scenarios: the IQM of Σ J_i / the reference's over (training seed,
  scenario × episode) with the same kind of interval, for all of them and for those inside the
  training distribution as registered, and each player's mean J_i.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import formation_env as fe

RUNS = Path("docs/rl/runs/residual")
SUITE = Path("docs/rl/suite_residual")
FIRST_SEED = 20_000
REFERENCE = "nash-nsb-all"
FLOORS = ("zero", "nash")


def specs(runs: list[Path]) -> list[str]:
    """The suite's policy specs: the reference, the floors, each run's final and untrained residual."""
    out = [REFERENCE, *FLOORS]
    for r in runs:
        k = r.name.rsplit("seed", 1)[1]
        out += [f"residual-s{k}=sb3:{r / 'model.zip'}", f"untrained-s{k}=sb3:{r / 'untrained' / 'model.zip'}"]
    return out


def groups(rows: list[dict], scenarios: list[str]) -> list[list[str]]:
    """Scenario IDs whose rows are equal for every policy and seed, grouped (in suite order)."""
    def key(sid):
        mine = sorted((r["policy"], r["seed"], r["cost_total"], tuple(r["player_costs"]), r["obstacle_collisions"],
                       r["vehicle_collisions"]) for r in rows if r["scenario"] == sid)
        return tuple(mine)
    seen: dict = {}
    for sid in scenarios:
        seen.setdefault(key(sid), []).append(sid)
    return list(seen.values())


def _matrix(by, policies, sid, seeds) -> np.ndarray:
    """Σ J_i of ``policies`` (rows) on ``sid``'s ``seeds`` (columns); ``by``: (policy, scenario, seed) -> row."""
    return np.array([[by[(p, sid, s)]["cost_total"] for s in seeds] for p in policies], dtype=float)


def _free(by, policies, sid, seeds) -> float:
    return float(np.mean([fe.contact_free(by[(p, sid, s)]) for p in policies for s in seeds]))


def report(rows: list[dict], runs: list[Path], scenarios: list[str], seeds: list[int], training: str) -> str:
    from rliable.metrics import aggregate_iqm as iqm

    from train.distribution import outside
    from train.stats import REPS, stratified_interval

    by = {(r["policy"], r["scenario"], r["seed"]): r for r in rows}
    np.random.seed(0)  # noqa: NPY002 - rliable draws its bootstrap from numpy's global generator
    ks = [r.name.rsplit("seed", 1)[1] for r in runs]
    learned, untrained = [f"residual-s{k}" for k in ks], [f"untrained-s{k}" for k in ks]
    grouped = groups(rows, scenarios)
    out = [f"{len(runs)} training seeds of the team residual (`{runs[0].parent}`, trained on `{training}`) on "
           f"{len(scenarios)} registered scenarios under the suite's perturbation, {len(seeds)} episodes each "
           f"(seeds {seeds[0]}–{seeds[-1]}), {len(rows):,} episodes in all, every policy on the same episodes, "
           f"against the reference the residuals correct (`{REFERENCE}`, every vehicle avoiding); made with "
           "`.venv/bin/python scripts/residual_suite.py`, the suite's rows in [suite_residual/](suite_residual/). "
           "Intervals: rliable's 95 % stratified bootstrap over (training seed, episode), runs resampled within "
           f"each episode, {REPS} resamples. \"inside\": the scenario as registered lies inside the training "
           "distribution (`train.distribution`); under the suite's perturbation (initial offsets up to 0.2 m) "
           "none does.", ""]
    dup = [g for g in grouped if len(g) > 1]
    out += [f"Counted once (equal rows for every policy and seed): {'; '.join(' = '.join(g) for g in dup)}."
            if dup else "No two scenarios give equal rows.", ""]
    out += ["| scenario | inside | reference Σ J_i | reference contact-free | untrained − reference [95 % CI] | "
            "learned − reference [95 % CI] | learned contact-free | `zero`, `nash` contact-free |",
            "|---|---|---:|---:|---:|---:|---:|---:|"]
    pooled = {"all": ([], []), "inside": ([], [])}       # ratio matrices (runs, episodes) of learned, untrained
    players = {"reference": [], "learned": []}
    for g in grouped:
        sid = g[0]
        ref = _matrix(by, [REFERENCE], sid, seeds)[0]
        L, U = _matrix(by, learned, sid, seeds), _matrix(by, untrained, sid, seeds)
        d = stratified_interval(L - ref[None], np.mean)
        du = stratified_interval(U - ref[None], np.mean)
        inside = not outside(training, sid)
        for part in ("all", "inside") if inside else ("all",):
            pooled[part][0].append(L / ref[None])
            pooled[part][1].append(U / ref[None])
        players["reference"] += [by[(REFERENCE, sid, s)]["player_costs"] for s in seeds]
        players["learned"] += [np.mean([by[(p, sid, s)]["player_costs"] for p in learned], axis=0) for s in seeds]
        floors = ", ".join(f"{_free(by, [f], sid, seeds):.0%}" for f in FLOORS)
        out.append(f"| {' = '.join(g)} | {'yes' if inside else 'no'} | {ref.mean():.4g} | "
                   f"{_free(by, [REFERENCE], sid, seeds):.0%} | {du[0]:+.3g} [{du[1]:+.3g}, {du[2]:+.3g}] | "
                   f"{d[0]:+.3g} [{d[1]:+.3g}, {d[2]:+.3g}] | {_free(by, learned, sid, seeds):.0%} | {floors} |")
    out += ["", "Pooled over the distinct scenarios: IQM of Σ J_i / the reference's over (training seed, scenario × "
            "episode).", "", "| scenarios | tasks | untrained residual | learned residual |", "|---|---:|---:|---:|"]
    for part, label in (("all", f"all {len(grouped)} distinct"), ("inside", "inside the training distribution, "
                                                                           "as registered")):
        Ls, Us = pooled[part]
        if not Ls:
            continue
        cells = []
        for M in (np.concatenate(Us, axis=1), np.concatenate(Ls, axis=1)):
            q = stratified_interval(M, iqm)
            cells.append(f"{q[0]:.4g} [{q[1]:.4g}, {q[2]:.4g}]")
        out.append(f"| {label} ({len(Ls)}) | {sum(m.shape[1] for m in Ls)} | {cells[0]} | {cells[1]} |")
    f = fe.get_scenario(training).formation
    R, P = np.array(players["reference"]), np.array(players["learned"])
    out += ["", "Each player's mean J_i over every distinct scenario's episodes (the learned residual's averaged over "
            "its training seeds first):", "", "| player | reference | learned residual | learned − reference |",
            "|---|---:|---:|---:|"]
    for i in range(f.n_vehicles):
        out.append(f"| {i}{' (leader)' if i == f.leader else ''} | {R[:, i].mean():.4g} | {P[:, i].mean():.4g} | "
                   f"{P[:, i].mean() - R[:, i].mean():+.3g} |")
    return "\n".join(out) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default=str(RUNS), help="folder of the residual run folders")
    ap.add_argument("--seeds", type=int, default=20, help="episodes per scenario")
    ap.add_argument("--scenarios", nargs="+", default=None, help="scenario IDs (default: every registered one)")
    ap.add_argument("--workers", type=int, default=2, help="suite worker processes")
    ap.add_argument("--suite", default=str(SUITE), help="the suite's folder (resumed if it exists)")
    ap.add_argument("--out", default="docs/rl/residual_suite.md")
    args = ap.parse_args()
    from formation_env.suite.engines import LocalEngine
    from formation_env.suite.evaluate import evaluate
    from train.files import write_atomic

    runs = sorted((p for p in Path(args.runs).glob("*") if (p / "meta.json").exists()),
                  key=lambda p: int(p.name.rsplit("seed", 1)[1]))
    if not runs:
        raise SystemExit(f"no finished run folder (with meta.json) under {args.runs}")
    training = {json.loads((r / "meta.json").read_text())["scenario"] for r in runs}
    if len(training) != 1:
        raise SystemExit(f"the runs under {args.runs} mix training scenarios: {sorted(training)}")
    scenarios = fe.list_scenarios() if args.scenarios is None else args.scenarios
    seeds = list(range(FIRST_SEED, FIRST_SEED + args.seeds))
    rows = evaluate(specs(runs), scenarios, seeds, args.suite, figures=False, engine=LocalEngine(args.workers))
    body = report(rows, runs, scenarios, seeds, training.pop())
    write_atomic(Path(args.out), body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

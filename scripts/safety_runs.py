"""The safety runs of the controller work: the default and the thesis preset at scale (docs/results.md).

    .venv/bin/python scripts/safety_runs.py [--part suite|random] [--out docs/results/safety]

``suite``: every registered scenario of the package but the two leader-only copies of the
static obstacle (for these presets the same task: counted once), 100 perturbed seeds each. ``random``:
``Formation-RandomObstacles-v0`` seeds 0-999, and the same with ``RandomObstacles(count=5,
gap=1.0)`` and ``count=6`` (registered here, in this process only). Both presets
(``nash-nsb-all``, ``nash-nsb-thesis``) on the same seeds. Rows go to ``<out>/<part>/`` and
resume like every suite; a table of contact-free share, contacts, recovery, command jumps and
re-activations is printed and written to ``<out>/<part>/safety.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

import formation_env as fe
from formation_env.scenarios import BUILTIN_SCENARIOS
from formation_env.suite.evaluate import Perturbation, evaluate

POLICIES = ["nash-nsb-all", "nash-nsb-thesis"]


def dense_random_obstacles(count: int) -> str:
    """``Formation-RandomObstacles-v0`` with ``count`` obstacles 1 m apart, registered in this process."""
    sid = f"Formation-RandomObstaclesDense{count}-v0"
    if sid not in fe.list_scenarios():
        base = fe.get_scenario("Formation-RandomObstacles-v0")
        fe.register(dataclasses.replace(base, id=sid, random_obstacles=fe.RandomObstacles(count=count, gap=1.0),
                                        description=f"RandomObstacles(count={count}, gap=1.0)"))
    return sid


def _share(group, test) -> str:
    return f"{100 * np.mean([test(r) for r in group]):.1f}%"


def table(rows: list[dict], scenarios: list[str]) -> str:
    out = ["| policy | scenario | episodes | contact-free | with an obstacle contact | with a vehicle contact | "
           "recovered (final formation < 5 cm) | max jump [m/s²] (median / max) | episodes with a re-activation "
           "within 1 s | closest centres of two vehicles [m] |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for p in POLICIES:
        for sid in scenarios + ["all of them"]:
            g = [r for r in rows if r["policy"] == p and (sid == "all of them" or r["scenario"] == sid)]
            if not g:
                continue
            n = len(g)
            free = _share(g, lambda r: r["obstacle_collisions"] == 0 and r["vehicle_collisions"] == 0)
            hit_obs = _share(g, lambda r: r["obstacle_collisions"] > 0)
            hit_veh = _share(g, lambda r: r["vehicle_collisions"] > 0)
            recovered = _share(g, lambda r: r["formation_error_final"] < 0.05)
            chatter = _share(g, lambda r: r["reactivations"] > 0)
            jumps = [r["max_command_jump"] for r in g]
            closest = min(r["min_vehicle_clearance"] for r in g) + 2 * fe.get_scenario(g[0]["scenario"]).vehicle_radius
            out.append(f"| {p} | {sid} | {n} | {free} | {hit_obs} | {hit_veh} | {recovered} | "
                       f"{np.median(jumps):.2f} / {max(jumps):.2f} | {chatter} | {closest:.3f} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=["suite", "random"], required=True)
    ap.add_argument("--out", default="docs/results/safety")
    ap.add_argument("--seeds", type=int, default=None,
                    help="only the first this many seeds (a quick look; the committed runs use all)")
    args = ap.parse_args()
    if args.seeds is not None and args.seeds < 1:
        ap.error(f"--seeds must be at least 1, got {args.seeds}")
    if args.part == "suite":   # the two leader-only copies of the static obstacle are the same task here
        scenarios = [s for s in BUILTIN_SCENARIOS
                     if s not in ("Formation-StaticObstacleLeader-v0", "Formation-StaticObstacleLeaderTight-v0")]
        seeds = list(range(100))
    else:
        scenarios = ["Formation-RandomObstacles-v0", dense_random_obstacles(5), dense_random_obstacles(6)]
        seeds = list(range(1000))
    seeds = seeds[:args.seeds] if args.seeds else seeds
    out = Path(args.out) / args.part
    rows = evaluate(POLICIES, scenarios, seeds, out, perturbation=Perturbation(), figures=False,
                    progress=sys.stderr.isatty())
    text = (f"{len(scenarios)} scenarios × {len(seeds)} seeds × {len(POLICIES)} policies, the suite's "
            f"perturbation; made with `.venv/bin/python scripts/safety_runs.py --part {args.part}`.\n\n"
            + table(rows, scenarios))
    (out / "safety.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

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
import functools
import json
import sys
from pathlib import Path

import numpy as np

import formation_env as fe
from formation_env.scenarios import BUILTIN_SCENARIOS
from formation_env.sim.metrics import NEAR, RECOVERY_TOL
from formation_env.sim.scenario import Scenario
from formation_env.suite.episode import run_episode
from formation_env.suite.evaluate import Perturbation, ci95, evaluate

POLICIES = ["nash-nsb-all", "nash-nsb-thesis"]
#: more time given to an episode of the default that did not recover [s]
EXTRA = 20.0


def dense_random_obstacles(count: int) -> str:
    """``Formation-RandomObstacles-v0`` with ``count`` obstacles 1 m apart, registered in this process."""
    sid = f"Formation-RandomObstaclesDense{count}-v0"
    if sid not in fe.list_scenarios():
        base = fe.get_scenario("Formation-RandomObstacles-v0")
        fe.register(dataclasses.replace(base, id=sid, random_obstacles=fe.RandomObstacles(count=count, gap=1.0),
                                        description=f"RandomObstacles(count={count}, gap=1.0)"))
    return sid


@dataclasses.dataclass(frozen=True)
class _Continued(Scenario):
    """A realized scenario that starts from a given state (the re-run of an episode, made longer)."""

    start_p: np.ndarray | None = None
    start_v: np.ndarray | None = None

    def initial_state(self, rng):
        return self.start_p.copy(), self.start_v.copy()


def longer(res, extra: float) -> Scenario:
    """The recorded episode's scenario as it ran (obstacles drawn, same start), ``extra`` s longer."""
    real = res.scenario
    fields = {f.name: getattr(real, f.name) for f in dataclasses.fields(Scenario)}
    fields["duration"] = real.duration + extra
    return _Continued(**fields, start_p=res.p[0].copy(), start_v=res.v[0].copy())


def _by_name(policy, scenario, seed=None):
    return fe.make_policy(policy, scenario)


def why_not_recovered(rows: list[dict]) -> str:
    """Each unrecovered episode re-run: was a slot blocked at the end, how late was the last
    encounter, and does it recover given ``EXTRA`` more seconds (a stuck team would not)."""
    out = ["| scenario | seed | final formation error [m] | last time a vehicle was within 1 m of an obstacle [s] | "
           f"a slot inside a safety circle in the last 5 s | final formation error with {EXTRA:g} s more [m] |",
           "|---|---:|---:|---:|---|---:|"]
    tally = {"blocked": 0, "late": 0, "recovered later": 0, "n": len(rows)}
    for r in sorted(rows, key=lambda r: (r["scenario"], r["seed"])):
        make = functools.partial(_by_name, r["policy"])
        row, res = run_episode(r["policy"], make, r["scenario"], r["seed"], Perturbation(),
                               scenario=fe.get_scenario(r["scenario"]))
        if row["formation_error_final"] != r["formation_error_final"]:
            raise RuntimeError(f"{r['scenario']} seed {r['seed']} did not repeat: the rows are not this code's")
        d = res.safety_radius
        clear = (np.linalg.norm(res.p[:, :, None] - res.obs_p[:, None], axis=-1) - res.obs_r
                 - res.scenario.vehicle_radius)
        near = np.flatnonzero((np.where(res.obs_present[:, None], clear, np.inf) < NEAR).any(axis=(1, 2)))
        last = float(res.t[near[-1]]) if near.size else 0.0
        end = res.t >= res.t[-1] - 5.0
        slot_gap = np.linalg.norm(res.p_d[end][:, :, None] - res.obs_p[end][:, None], axis=-1) - d
        blocked = bool((np.where(res.obs_present[end][:, None], slot_gap, np.inf) < 0).any())
        more = fe.simulate(longer(res, EXTRA), fe.make_policy(r["policy"], res.scenario), seed=r["seed"])
        S = len(res.t)
        if not np.array_equal(more.p[:S], res.p):
            raise RuntimeError(f"{r['scenario']} seed {r['seed']}: the longer run left the recorded one")
        final = more.metrics["formation_error_final"]
        tally["blocked"] += blocked
        tally["late"] += last >= res.t[-1] - 5.0
        tally["recovered later"] += final < RECOVERY_TOL
        out.append(f"| {r['scenario']} | {r['seed']} | {r['formation_error_final']:.3f} | {last:.1f} | "
                   f"{'yes' if blocked else 'no'} | {final:.3f} |")
    head = (f"{tally['n']} episodes: in {tally['blocked']} a desired slot lay inside an obstacle's safety circle in "
            f"the last 5 s; in {tally['late']} a vehicle was within 1 m of an obstacle in the last 5 s; "
            f"{tally['recovered later']} recovered (below {RECOVERY_TOL * 100:g} cm) given {EXTRA:g} s more.\n\n")
    return head + "\n".join(out)


def _share(group, test) -> str:
    return f"{100 * np.mean([test(r) for r in group]):.1f}%"


def table(rows: list[dict], scenarios: list[str], policies=POLICIES) -> str:
    out = ["| policy | scenario | episodes | contact-free | with an obstacle contact | with a vehicle contact | "
           "recovered (final formation < 5 cm) | max jump [m/s²] (median / max) | episodes with a re-activation "
           "within 1 s | closest centres of two vehicles [m] |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for p in policies:
        for sid in scenarios + ["all of them"]:
            g = [r for r in rows if r["policy"] == p and (sid == "all of them" or r["scenario"] == sid)]
            if not g:
                continue
            n = len(g)
            free = _share(g, fe.contact_free)
            hit_obs = _share(g, lambda r: r["obstacle_collisions"] > 0)
            hit_veh = _share(g, lambda r: r["vehicle_collisions"] > 0)
            recovered = _share(g, lambda r: r["formation_error_final"] < RECOVERY_TOL)
            chatter = _share(g, lambda r: r["reactivations"] > 0)
            jumps = [r["max_command_jump"] for r in g]
            closest = min(r["min_vehicle_clearance"] for r in g) + 2 * fe.get_scenario(g[0]["scenario"]).vehicle_radius
            out.append(f"| {p} | {sid} | {n} | {free} | {hit_obs} | {hit_veh} | {recovered} | "
                       f"{np.median(jumps):.2f} / {max(jumps):.2f} | {chatter} | {closest:.3f} |")
    return "\n".join(out)


def _split_sides(scenario, seed=None):
    """The default with ``team_sides=False``: each vehicle picks its own side of a cluster."""
    d = fe.NASH_NSB_PRESETS[POLICIES[0]]
    return fe.NashNSBBCPolicy(scenario, params=dataclasses.replace(d, nsb=dataclasses.replace(d.nsb, team_sides=False)))


def paired(rows: list[dict], other: list[dict]) -> str:
    """The default against ``no-team-sides`` on the same (scenario, seed): recovery and Σ J_i."""
    mine = {(r["scenario"], r["seed"]): r for r in rows if r["policy"] == POLICIES[0]}
    pairs = [(mine[r["scenario"], r["seed"]], r) for r in other if (r["scenario"], r["seed"]) in mine]
    if not pairs:
        return ""
    ok = [(a["formation_error_final"] < RECOVERY_TOL, b["formation_error_final"] < RECOVERY_TOL) for a, b in pairs]
    diff, half = ci95([a["cost_total"] - b["cost_total"] for a, b in pairs])
    return (f"Paired on the same {len(pairs)} (scenario, seed): the default recovered {sum(a for a, _ in ok)}, "
            f"`no-team-sides` {sum(b for _, b in ok)}; {sum(a and not b for a, b in ok)} recovered only with team "
            f"sides, {sum(b and not a for a, b in ok)} only without. Σ J_i of the default minus `no-team-sides`: "
            f"{diff:+.4g} ± {half:.2g} (mean ± 95% CI half width over the pairs).")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=["suite", "random", "random-split"], required=True,
                    help="random-split: the random part with team_sides=False, compared paired with 'random'")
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
    policies = {"no-team-sides": _split_sides} if args.part == "random-split" else POLICIES
    rows = evaluate(policies, scenarios, seeds, out, perturbation=Perturbation(), figures=False,
                    progress=sys.stderr.isatty())
    text = (f"{len(scenarios)} scenarios × {len(seeds)} seeds × {len(policies)} policies, the suite's "
            f"perturbation; made with `.venv/bin/python scripts/safety_runs.py --part {args.part}`.\n\n"
            + table(rows, scenarios, list(policies)))
    if args.part == "random-split":
        done = Path(args.out) / "random" / "episodes.jsonl"
        if done.exists():
            text += "\n\n" + paired([json.loads(line) for line in done.open()], rows)
        (out / "safety.md").write_text(text + "\n")
        print(text)
        return 0
    unrecovered = [r for r in rows if r["policy"] == POLICIES[0] and r["formation_error_final"] >= RECOVERY_TOL]
    if unrecovered:
        text += ("\n\nEvery episode of the default that did not recover, run again (same seed, same start, same "
                 f"obstacles) and then for {EXTRA:g} s more:\n\n" + why_not_recovered(unrecovered))
    (out / "safety.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The ``formation-env`` command: list the scenarios, run them, evaluate policies on them.

``formation-env list [--ids] [--thesis]``, ``formation-env policies``
``formation-env run <ID> [<ID> ...] [--avoid all|leader|none] [--seed S] [--out DIR] [--gif]``
prints the metrics as a table and writes the thesis's figures for each run as PNG.
``formation-env evaluate [--policies P ...] [--scenarios ID ...] [--seeds K] [--out DIR]``
runs the evaluation suite (:mod:`formation_env.suite.evaluate`); resumes in an existing DIR.
Policies are specs of the policy registry (``formation-env policies`` lists them).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ._validate import seed_value
from .control.nash_nsb import AVOID_MODES, NashNSBBCPolicy
from .control.registry import default_policies, list_policies, policy_entry
from .envs.simulate import simulate
from .errors import FormationEnvError, InvalidArgumentError, UnknownScenarioError
from .progress import Progress
from .scenarios import get_scenario, list_scenarios
from .scenarios.registry import LIST_HINT
from .sim.metrics import METRIC_UNITS


def _fmt(x) -> str:
    if isinstance(x, int):
        return str(x)
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.3f}"


def metrics_table(rows: dict[str, dict]) -> str:
    """Markdown table of metrics: one column per metric for several runs, one row for one."""
    names = list(rows)
    labels = [f"{k} [{u}]" if u else k for k, u in METRIC_UNITS.items()]
    if len(names) == 1:
        lines = ["| metric | " + names[0] + " |", "|---|---:|"]
        lines += [f"| {lab} | {_fmt(rows[names[0]][k])} |" for lab, k in zip(labels, METRIC_UNITS, strict=True)]
        return "\n".join(lines)
    lines = ["| run | " + " | ".join(labels) + " |", "|---|" + "---:|" * len(labels)]
    for n in names:
        lines.append(f"| {n} | " + " | ".join(_fmt(rows[n][k]) for k in METRIC_UNITS) + " |")
    return "\n".join(lines)


def _cmd_list(args) -> int:
    ids = [s for s in list_scenarios() if not args.thesis or get_scenario(s).thesis_figures != "-"]
    if args.ids:
        print("\n".join(ids))
        return 0
    width = max(map(len, ids))
    for sid in ids:
        sc = get_scenario(sid)
        figs = f"thesis Figs. {sc.thesis_figures}" if sc.thesis_figures != "-" else "not in the thesis"
        print(f"{sid:<{width}}  reference={sc.reference_policy:<18}  {figs:<24}  {sc.description}")
    return 0


def _policy_lines() -> list[str]:
    """One line per registered policy: its spec form and what it is (``policies`` and ``evaluate --help``)."""
    lines = []
    for name in list_policies():
        entry = policy_entry(name)
        shown = f"{name}:<argument>" if entry.takes_argument else name
        lines.append(f"{shown:<22}  {entry.description}")
    return lines


def _cmd_policies(args) -> int:
    print("\n".join(_policy_lines()))
    return 0


def _cmd_run(args) -> int:
    from .suite import figures as plotting  # lazy: matplotlib only when figures are drawn

    scenarios = [get_scenario(i) for i in args.ids]  # fail on a bad ID before running any
    seed = seed_value("--seed", args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table, written = {}, []
    with Progress(len(scenarios), "runs", enabled=True if args.progress else None) as bar:
        for sc in scenarios:
            policy = NashNSBBCPolicy(sc, avoid=args.avoid)
            res = simulate(sc, policy, seed=seed)
            table[f"{sc.id} (avoid={policy.avoid}, seed={seed})"] = res.metrics
            written += _write_outputs(plotting, res, sc.id, policy.avoid, args, out)
            bar.update()
    print(metrics_table(table))
    print("\nwrote:\n" + "\n".join(f"  {p}" for p in written))
    return 0


def _write_outputs(plotting, res, sid, avoid, args, out: Path) -> list[Path]:
    stem = f"{sid}_{avoid}"
    written = []
    # in leader mode NSB shapes the leader's reference and the Nash law tracks it
    applied = "applied (Nash on the NSB-shaped reference)" if avoid == "leader" else "applied (Nash + NSB)"
    for name, draw in (("phase_plane", plotting.phase_plane),
                       ("position_errors", plotting.position_errors),
                       ("controls", lambda r, p: plotting.leader_controls(r, p, applied=applied)),
                       ("clearances", plotting.clearances),
                       ("formation_graph", lambda r, p: plotting.formation_graph(r.scenario.formation, p))):
        path = out / f"{stem}_{name}.png"
        draw(res, path)
        written.append(path)
    (out / f"{stem}_metrics.json").write_text(json.dumps(
        {"id": sid, "avoid": avoid, "seed": args.seed,
         "metrics": {k: (v if math.isfinite(v) else str(v)) for k, v in res.metrics.items()}},
        indent=2) + "\n")
    written.append(out / f"{stem}_metrics.json")
    if args.gif:
        written.append(plotting.animate(res, out / f"{stem}.gif", progress=True if args.progress else None))
    return written


def _cmd_evaluate(args) -> int:
    from .suite.engines import make_engine
    from .suite.evaluate import MAX_EPISODES, Perturbation, evaluate, resolve_policies

    names = args.policies or default_policies()
    factories, descriptions = resolve_policies(names)
    scenarios = args.scenarios or list_scenarios()
    if args.seeds < 1:
        raise InvalidArgumentError(f"--seeds must be >= 1, got {args.seeds}")
    if args.first_seed < 0:
        raise InvalidArgumentError(f"--first-seed must be >= 0, got {args.first_seed}")
    if len(factories) * len(scenarios) * args.seeds > MAX_EPISODES:      # before a list of seeds is built
        raise InvalidArgumentError(f"{len(factories) * len(scenarios) * args.seeds:,} episodes asked for; a suite "
                                   f"holds at most {MAX_EPISODES:,} (split --seeds over --first-seed ranges)")
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    engine = make_engine(args.engine, args.workers, args.address)
    evaluate(factories, scenarios, seeds, args.out, perturbation=Perturbation(), figures=not args.no_figures,
             progress=True if args.progress else None, descriptions=descriptions, engine=engine)
    print((Path(args.out) / "summary.md").read_text())
    print(f"wrote {Path(args.out) / 'episodes.jsonl'}, summary.md" + ("" if args.no_figures else ", figures/"))
    return 0


def _version() -> str:
    from importlib.metadata import version

    return version("formation_env")


DESCRIPTION = "Formation control among obstacles: list the scenarios, run them with the reference controller, " \
              "evaluate policies on them."
EXAMPLES = """examples:
  formation-env list --thesis
  formation-env run Formation-MovingObstacle-v0 --gif
  formation-env evaluate --policies nash-nsb-all zero --seeds 5 --out eval/"""


def _policy_epilog() -> str:
    return "policies (name[:argument], optionally label=name):\n" + "\n".join("  " + ln for ln in _policy_lines())


def build_parser() -> argparse.ArgumentParser:
    raw = argparse.RawDescriptionHelpFormatter
    ap = argparse.ArgumentParser(prog="formation-env", description=DESCRIPTION, epilog=EXAMPLES, formatter_class=raw)
    ap.add_argument("--version", action="version", version=f"formation-env {_version()}")
    sub = ap.add_subparsers(dest="command", required=True)
    lst = sub.add_parser("list", help="list the registered scenarios")
    lst.add_argument("--ids", action="store_true", help="print the IDs only, one a line")
    lst.add_argument("--thesis", action="store_true", help="only the scenarios of thesis figures")
    lst.set_defaults(func=_cmd_list)
    pol = sub.add_parser("policies", help="list the registered policies")
    pol.set_defaults(func=_cmd_policies)
    run = sub.add_parser("run", help="run scenarios with the reference controller",
                         description="Run scenarios with the reference controller (Nash + NSB); print the "
                         "metrics and write the figures of each run.")
    run.add_argument("ids", nargs="+", metavar="ID", help="scenario ID(s), e.g. Formation-MovingObstacle-v0")
    run.add_argument("--avoid", choices=AVOID_MODES, default=None,
                     help="who avoids obstacles (default: the scenario's)")
    run.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    run.add_argument("--out", default="out", help="folder for figures and metrics (default out/)")
    run.add_argument("--gif", action="store_true", help="also write an animation of the run")
    run.add_argument("--progress", action="store_true", help="show a progress bar even off a terminal")
    run.set_defaults(func=_cmd_run)
    ev = sub.add_parser("evaluate", help="evaluate policies on scenarios over seeds (resumable)",
                        description="Run every policy on every scenario over K seeds; write episodes.jsonl, "
                        "summary.md and figures. An existing --out is resumed.",
                        epilog=_policy_epilog(), formatter_class=raw)
    ev.add_argument("--policies", nargs="+", metavar="P",
                    help="policy specs [label=]name[:argument] (default: every policy that takes no "
                    "argument; see `formation-env policies`), e.g. zero or mine=sb3:<model.zip>")
    ev.add_argument("--scenarios", nargs="+", metavar="ID", help="scenario IDs (default: every one)")
    ev.add_argument("--seeds", type=int, default=20, help="number of seeds K (default 20)")
    ev.add_argument("--first-seed", type=int, default=0, help="seeds run from here (default 0)")
    ev.add_argument("--out", default="eval", help="folder of the suite; an existing one is resumed (default eval/)")
    ev.add_argument("--engine", default="local", metavar="NAME",
                    help="who runs the episodes: local (processes here, the default) or ray (a Ray cluster)")
    ev.add_argument("--workers", type=int, default=None, metavar="K",
                    help="local: worker processes (default 1, in this process); ray without --address: "
                    "CPUs of the local Ray it starts (default: all)")
    ev.add_argument("--address", default=None, metavar="ADDR",
                    help="ray: the cluster to submit to ('auto': the one this node is part of)")
    ev.add_argument("--no-figures", action="store_true", help="skip the comparison figures")
    ev.add_argument("--progress", action="store_true", help="show a progress bar even off a terminal")
    ev.set_defaults(func=_cmd_evaluate)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except FormationEnvError as exc:
        if isinstance(exc, UnknownScenarioError):  # a shell user lists them with a command, not Python
            exc = UnknownScenarioError(str(exc).replace(LIST_HINT, "`formation-env list`"))
        print(f"formation-env: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

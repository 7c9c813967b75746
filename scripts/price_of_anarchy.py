"""The price of anarchy of the formation game, in closed loop: Nash against the cooperative optimum.

    .venv/bin/python scripts/price_of_anarchy.py [--seeds 20] [--out docs/results/price_of_anarchy]

On every registered scenario, over the suite's perturbed seeds, each scenario's reference
controller (the receding-horizon Nash gain with its obstacle layer) against the same
controller with the cooperative gain (``coop-nsb``: one planner minimising Σ J_i over the same
horizon, :mod:`formation_env.control.cooperative`). The price of anarchy of an episode is
``Σ J_i(Nash) / Σ J_i(cooperative)`` on the same seed. Rows go to ``<out>/episodes.jsonl``
(resumable, as every suite); the table to ``<out>/price_of_anarchy.md`` and the figure to
``docs/img/price_of_anarchy.png``.

In receding horizon the cooperative law optimises each horizon's Σ J_i, not the episode's, so
an episode's ratio can fall below 1: the game's equilibrium is then the cheaper closed loop.
"""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

import numpy as np

import formation_env as fe
from formation_env.scenarios import BUILTIN_SCENARIOS
from formation_env.suite.evaluate import Perturbation, evaluate

POLICIES = {"nash": "the scenario's reference: the Nash gain + its obstacle layer",
            "cooperative": "coop-nsb: the cooperative gain (min Σ J_i) + the same obstacle layer"}
FIGURE = Path("docs/img/price_of_anarchy.png")


def _make(name: str, scenario, seed=None):
    return fe.make_policy(scenario.reference_policy if name == "nash" else "coop-nsb", scenario)


def _pairs(rows: list[dict]) -> dict:
    """scenario -> list of (nash row, cooperative row) on the same seed."""
    by = {(r["policy"], r["scenario"], r["seed"]): r for r in rows}
    out: dict = {}
    for (p, sc, seed), r in sorted(by.items(), key=lambda kv: (kv[0][1], kv[0][2])):
        if p == "nash" and ("cooperative", sc, seed) in by:
            out.setdefault(sc, []).append((r, by["cooperative", sc, seed]))
    return out


def table(rows: list[dict]) -> tuple[str, dict]:
    """The Markdown table and each scenario's per-seed ratios."""
    out = ["| scenario | reference law | episodes | Σ J_i Nash (mean) | Σ J_i cooperative (mean) | "
           "price of anarchy: ratio of means | per-seed ratio, median (min – max) | contact-free Nash / cooperative |",
           "|---|---|---:|---:|---:|---:|---:|---:|"]
    ratios = {}
    for sc, pairs in _pairs(rows).items():
        nash = np.array([a["cost_total"] for a, _ in pairs])
        coop = np.array([b["cost_total"] for _, b in pairs])
        r = nash / coop
        ratios[sc] = r
        out.append(f"| {sc} | `{fe.get_scenario(sc).reference_policy}` | {len(pairs)} | {nash.mean():.4g} | "
                   f"{coop.mean():.4g} | {nash.mean() / coop.mean():.3f} | {np.median(r):.3f} "
                   f"({r.min():.3f} – {r.max():.3f}) | {np.mean([fe.contact_free(a) for a, _ in pairs]):.0%} / "
                   f"{np.mean([fe.contact_free(b) for _, b in pairs]):.0%} |")
    every = np.concatenate(list(ratios.values()))
    out.append(f"| **every (scenario, seed)** | | {every.size} | | | | {np.median(every):.3f} "
               f"({every.min():.3f} – {every.max():.3f}) | |")
    return "\n".join(out), ratios


def players(rows: list[dict], scenario: str) -> str:
    """Each player's mean J_i under both laws on one scenario: who pays for the anarchy."""
    pairs = _pairs(rows).get(scenario, [])
    if not pairs:
        return ""
    nash = np.mean([a["player_costs"] for a, _ in pairs], axis=0)
    coop = np.mean([b["player_costs"] for _, b in pairs], axis=0)
    leader = fe.get_scenario(scenario).formation.leader
    out = ["| player | J_i Nash (mean) | J_i cooperative (mean) | Nash / cooperative |", "|---|---:|---:|---:|"]
    for i, (a, b) in enumerate(zip(nash, coop, strict=True)):
        out.append(f"| {i}{' (leader)' if i == leader else ''} | {a:.4g} | {b:.4g} | {a / b:.3f} |")
    return "\n".join(out)


def open_loop_line(scenario: str = "Formation-Free-v0") -> str:
    """The one-shot game's worst-case price of anarchy for a scenario's team (no receding horizon)."""
    from formation_env.control.cooperative import open_loop_price_of_anarchy

    sc = fe.get_scenario(scenario)
    game = fe.make_policy(sc.reference_policy, sc).game          # the reference's own game
    worst, _ = open_loop_price_of_anarchy(game)
    return (f"One game, open loop over its {game.horizon:g} s horizon, on the thesis's team (`{sc.formation.name}`): "
            f"the worst ratio over every initial error is {worst:.4f} "
            f"(`formation_env.control.cooperative.open_loop_price_of_anarchy`).")


def figure(ratios: dict, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = list(ratios)
    fig = Figure(figsize=(9, 0.42 * len(names) + 1.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for k, sc in enumerate(names):
        r = ratios[sc]
        ax.plot([r.min(), r.max()], [k, k], color="0.6", lw=1)
        ax.plot(r, np.full(r.size, k), "o", ms=2.5, color="C0", alpha=0.5)
        ax.plot(np.median(r), k, "D", color="C3", ms=5)
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    ax.set_yticks(range(len(names)), [n.removeprefix("Formation-").removesuffix("-v0") for n in names], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("Σ J_i(Nash) / Σ J_i(cooperative) on the same seed (dots: seeds, diamond: median)")
    ax.set_title("price of anarchy of the receding-horizon formation game, closed loop", fontsize=10)
    ax.grid(alpha=0.3, axis="x")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--out", default="docs/results/price_of_anarchy")
    ap.add_argument("--figure", default=str(FIGURE))
    args = ap.parse_args()
    factories = {name: functools.partial(_make, name) for name in POLICIES}
    rows = evaluate(factories, list(BUILTIN_SCENARIOS), list(range(args.seeds)), args.out,
                    perturbation=Perturbation(), figures=False, progress=sys.stderr.isatty(), descriptions=POLICIES)
    text, ratios = table(rows)
    figure(ratios, Path(args.figure))
    head = (f"{len(ratios)} scenarios × {args.seeds} perturbed seeds (the suite's `Perturbation`), both laws on "
            f"the same seeds (`scripts/price_of_anarchy.py --seeds {args.seeds}`).\n\n")
    who = players(rows, "Formation-RandomObstacles-v0")
    body = (head + text + "\n\nPer player on Formation-RandomObstacles-v0:\n\n" + who + "\n\n"
            + open_loop_line() + "\n")
    (Path(args.out) / "price_of_anarchy.md").write_text(body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

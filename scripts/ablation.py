"""The reference controller's mechanisms switched off one at a time, on the default suite (README table).

    .venv/bin/python scripts/ablation.py [--seeds 20] [--out docs/results/ablation]

Runs the thesis preset (``nash-nsb-thesis``), the default (``nash-nsb-all``) and the default
with each mechanism the package adds switched off, on every registered scenario of the
package except the two leader-only copies of ``Formation-StaticObstacle-v0`` (for a controller
with its own settings they are the same task: counted once) and on dense random obstacles
(``RandomObstacles(count=6, gap=1.0)``, where safety circles overlap), over the suite's
perturbed seeds. Rows go to ``<out>/episodes.jsonl`` (resumable, as every suite); the table is printed and
written to ``<out>/ablation.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
from pathlib import Path

import numpy as np

import formation_env as fe
from formation_env.scenarios import BUILTIN_SCENARIOS
from formation_env.suite.evaluate import Perturbation, ci95, evaluate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from safety_runs import dense_random_obstacles  # noqa: E402

DEFAULT = fe.NASH_NSB_PRESETS["nash-nsb-all"]


def _nsb(**changes) -> fe.NashNSBParams:
    return dataclasses.replace(DEFAULT, nsb=dataclasses.replace(DEFAULT.nsb, **changes))


VARIANTS = {   # name -> (params, why the mechanism is there)
    "nash-nsb-thesis": (fe.NASH_NSB_PRESETS["nash-nsb-thesis"], "the thesis's law as literally as it runs"),
    "nash-nsb-all": (DEFAULT, "the package's default"),
    "switched": (_nsb(activation="switched"),
                 "barrier constraints in one QP instead of switched tasks (release 0.1's activation circle, "
                 "look-ahead, hysteresis band and primary task): a command continuous in the state"),
    "no-push": (_nsb(min_slide=0.0), "a tangential push, growing from zero, against head-on deadlock"),
    "no-enclosing-circles": (_nsb(enclose_clusters=False),
                             "overlapping safety circles gone round as one, so no wedge between them holds a vehicle"),
    "no-team-sides": (_nsb(team_sides=False),
                      "one side of a cluster for the whole team, so that two vehicles pressed together are "
                      "not pushed into each other"),
    "no-vehicle-avoidance": (dataclasses.replace(DEFAULT, vehicle_safety_distance=None),
                             "the other vehicles as constraints of the same QP (0.5 m between centres)"),
}
SCENARIOS = [s for s in BUILTIN_SCENARIOS
             if s not in ("Formation-StaticObstacleLeader-v0", "Formation-StaticObstacleLeaderTight-v0")]
SCENARIOS.append(dense_random_obstacles(6))     # where circles overlap: what the enclosing circles are for


def _make(params, scenario, seed=None):
    return fe.NashNSBBCPolicy(scenario, params=params)


def table(rows: list[dict]) -> str:
    out = ["| configuration | episodes | contact-free | vehicles touching an obstacle (mean) | Σ J_i | "
           "Σ J_i minus the default's, paired | formation RMS [m] | recovered (final < 5 cm) | "
           "max jump [m/s²] (median / max) | reactivations (mean) | why it is there |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    default = {(r["scenario"], r["seed"]): r["cost_total"] for r in rows if r["policy"] == "nash-nsb-all"}
    for name, (_, why) in VARIANTS.items():
        g = [r for r in rows if r["policy"] == name]
        if not g:
            continue
        diff, diff_half = ci95([r["cost_total"] - default[r["scenario"], r["seed"]] for r in g
                                if (r["scenario"], r["seed"]) in default])
        free = np.mean([fe.contact_free(r) for r in g])
        cost, half = ci95([r["cost_total"] for r in g])
        jumps = [r["max_command_jump"] for r in g]
        touching = np.mean([r["vehicles_in_contact"] for r in g])
        out.append(f"| `{name}` | {len(g)} | {100 * free:.1f}% | {touching:.2f} | "
                   f"{cost:.4g} ± {half:.2g} | {'—' if name == 'nash-nsb-all' else f'{diff:+.4g} ± {diff_half:.2g}'} | "
                   f"{np.mean([r['formation_error_rms'] for r in g]):.3f} | "
                   f"{100 * np.mean([r['formation_error_final'] < 0.05 for r in g]):.1f}% | "
                   f"{np.median(jumps):.2f} / {max(jumps):.2f} | {np.mean([r['reactivations'] for r in g]):.2f} | "
                   f"{why} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--out", default="docs/results/ablation")
    args = ap.parse_args()
    factories = {name: functools.partial(_make, params) for name, (params, _) in VARIANTS.items()}
    rows = evaluate(factories, SCENARIOS, list(range(args.seeds)), args.out, perturbation=Perturbation(),
                    figures=False, progress=sys.stderr.isatty(), descriptions={k: v[1] for k, v in VARIANTS.items()})
    text = table(rows)
    head = (f"{len(SCENARIOS)} scenarios × {args.seeds} perturbed seeds (the suite's `Perturbation`), every "
            f"configuration on the same seeds; Σ J_i as mean ± 95% CI half width over episodes, and its "
            f"difference to the default's on the same (scenario, seed), the same way.\n\n")
    (Path(args.out) / "ablation.md").write_text(head + text + "\n")
    print(head + text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

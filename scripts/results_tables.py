"""The tables of docs/results.md from the suite's rows, duplicated scenarios counted once.

    .venv/bin/python scripts/results_tables.py [--rows docs/results/episodes.jsonl]

The three ``Formation-StaticObstacle*`` IDs differ only in the reference's own avoidance mode,
which the suite's explicit policies override: for every policy here they are one task, so only
``Formation-StaticObstacle-v0`` is counted. Prints two Markdown tables: every policy over all
(distinct) scenarios, and the reference against each other policy paired on shared
(scenario, seed) episodes (mean difference of Σ J_i with the 95% interval over those pairs).
With ``--write docs/results.md`` they, and the per-scenario matrix of five policies, replace the
blocks between that file's ``<!-- results_tables: NAME -->`` and ``<!-- /results_tables -->``
lines instead.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np

from formation_env.sim.metrics import contact_free
from formation_env.suite.evaluate import _matrix, ci95, read_rows

SAME_TASK = ("Formation-StaticObstacleLeader-v0", "Formation-StaticObstacleLeaderTight-v0")
REFERENCE = "nash-nsb-all"
#: the policies of docs/results.md's per-scenario matrix (every one is in the suite's summary.md)
MATRIX = ["nash-nsb-all", "nash-cbf", "consensus-apf", "nash-nsb-leader-3r", "nash-nsb-thesis"]


def _fmt(mean: float, half: float) -> str:
    return f"{mean:.3g} ± {half:.2g}"


def overall(rows: list[dict], policies: list[str]) -> str:
    out = ["| policy | episodes | contact-free | obstacle contacts | vehicle contacts | formation RMS [m] | "
           "final formation [m] | Σ J_i | max jump [m/s²] (median / max) | reactivations (mean) |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for p in policies:
        g = [r for r in rows if r["policy"] == p]
        free = np.mean([contact_free(r) for r in g])
        jumps = [r["max_command_jump"] for r in g]
        out.append(f"| {p} | {len(g)} | {100 * free:.0f}% | {_fmt(*ci95([r['obstacle_collisions'] for r in g]))} | "
                   f"{_fmt(*ci95([r['vehicle_collisions'] for r in g]))} | "
                   f"{_fmt(*ci95([r['formation_error_rms'] for r in g]))} | "
                   f"{_fmt(*ci95([r['formation_error_final'] for r in g]))} | "
                   f"{_fmt(*ci95([r['cost_total'] for r in g]))} | "
                   f"{np.median(jumps):.2f} / {max(jumps):.2f} | {np.mean([r['reactivations'] for r in g]):.2f} |")
    return "\n".join(out)


def paired(rows: list[dict], policies: list[str]) -> str:
    by = {(r["policy"], r["scenario"], r["seed"]): r for r in rows}
    keys = sorted({(r["scenario"], r["seed"]) for r in rows if r["policy"] == REFERENCE})
    out = [f"| policy | pairs | Σ J_i − {REFERENCE}'s (mean ± 95% CI over pairs) | both contact-free | "
           f"only {REFERENCE} contact-free | only the other contact-free |", "|---|---:|---:|---:|---:|---:|"]
    for p in policies:
        if p == REFERENCE:
            continue
        pairs = [(by[(REFERENCE, *k)], by[(p, *k)]) for k in keys if (p, *k) in by]
        diff = [b["cost_total"] - a["cost_total"] for a, b in pairs]
        free = [(contact_free(a), contact_free(b)) for a, b in pairs]
        out.append(f"| {p} | {len(pairs)} | {_fmt(*ci95(diff))} | {sum(x and y for x, y in free)} | "
                   f"{sum(x and not y for x, y in free)} | {sum(y and not x for x, y in free)} |")
    return "\n".join(out)


def per_scenario(rows: list[dict], policies: list[str]) -> str:
    """Contact-free share · Σ J_i per scenario: the suite summary's own matrix, for these policies."""
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault((r["policy"], r["scenario"]), []).append(r)
    return "\n".join(_matrix(groups, policies, list(dict.fromkeys(r["scenario"] for r in rows))))


def write_blocks(path: Path, blocks: dict[str, str]) -> None:
    """Replace each ``<!-- results_tables: NAME -->`` ... ``<!-- /results_tables -->`` block of ``path``."""
    text = path.read_text()
    for name, body in blocks.items():
        pattern = re.compile(rf"(<!-- results_tables: {name} -->\n).*?(\n<!-- /results_tables -->)", re.S)
        if not pattern.search(text):
            raise SystemExit(f"{path} has no '<!-- results_tables: {name} -->' block")
        text = pattern.sub(lambda m, body=body: m.group(1) + body + m.group(2), text)
    path.write_text(text)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default="docs/results/episodes.jsonl")
    ap.add_argument("--write", type=Path, default=None, help="replace the tables in this Markdown file")
    args = ap.parse_args()
    rows = [r for r in read_rows(args.rows) if r["scenario"] not in SAME_TASK]
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    n_sc = len({r["scenario"] for r in rows})
    summary = (f"{len(rows)} episodes: {len(policies)} policies × {n_sc} distinct scenarios × their seeds; "
               "mean ± 95% CI half width (Student t) over episodes.\n\n" + overall(rows, policies)
               + f"\n\nPaired on the same (scenario, seed) episodes, against {REFERENCE}:\n\n" + paired(rows, policies))
    matrix = per_scenario(rows, [p for p in MATRIX if p in policies])
    if args.write is not None:
        write_blocks(args.write, {"overall": summary, "per-scenario": matrix})
    else:
        print(summary + "\n\n" + matrix)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

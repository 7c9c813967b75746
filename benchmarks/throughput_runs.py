"""The paired ratios of several full runs of ``throughput.py``: median and range over the runs.

    python benchmarks/throughput_runs.py benchmarks/throughput_runs/run-*.json [--out FILE.md]

Each run's ratio is already the median over its repeats of the two rates measured in the same
repeat; this table gives, per case and peer, the median of those over the runs and their
smallest and largest value, and the number of runs that had the case.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path


def table(runs: list[dict]) -> str:
    cases: dict[str, dict[str, list[float]]] = {}
    for run in runs:
        for case, peers in run["paired_ratio_median"].items():
            for peer, value in peers.items():
                cases.setdefault(case, {}).setdefault(peer, []).append(value)
    rates: dict[str, list[float]] = {}
    for run in runs:
        for case, value in run["median"].items():
            rates.setdefault(case, []).append(value)
    lines = [f"{len(runs)} runs; ratios: median over runs of each run's paired ratio (min – max)\n",
             "| case | env steps/s, median of run medians (min – max) | peer | ratio | min – max | runs |",
             "|---|---:|---|---:|---:|---:|"]
    for case, r in rates.items():
        rate = f"{statistics.median(r):,.0f} ({min(r):,.0f} – {max(r):,.0f})"
        peers = cases.get(case, {"–": []})
        for peer, values in peers.items():
            if values:
                lines.append(f"| {case} | {rate} | {peer} | {statistics.median(values):.3g}× | "
                             f"{min(values):.3g} – {max(values):.3g} | {len(values)} |")
            else:
                lines.append(f"| {case} | {rate} | – | – | – | {len(r)} |")
            rate = ""
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="JSON files written by throughput.py --json")
    ap.add_argument("--out", help="write the Markdown table here too")
    args = ap.parse_args()
    runs = []
    for name in args.runs:
        try:
            runs.append(json.loads(Path(name).read_text()))
        except (OSError, json.JSONDecodeError) as exc:
            print(f"error: cannot read run {name}: {exc}", file=sys.stderr)
            sys.exit(2)
    text = table(runs)
    print(text, end="")
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()

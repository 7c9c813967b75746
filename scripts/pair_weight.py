"""How soft the vehicle pairs' constraint must be for no pair to re-activate within 1 s (README).

    .venv/bin/python scripts/pair_weight.py [--out docs/results/pair_weight]

Runs the default controller on every thesis scenario whose reference avoids with every vehicle
(unperturbed, as the README's thesis runs), once per value of ``NSBParams.vehicle_weight``, the
penalty weight of the constraint between two vehicles (default 100; obstacles weigh 1e4), and
with the soft weight and a larger distance asked between centres (``vehicle_safety_distance``,
default 0.5 m), and writes ``<out>/pair_weight.md``: re-activations within 1 s, the largest command step, the closest
centres of two vehicles and contacts, summed or taken over the scenarios.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import formation_env as fe
from formation_env.scenarios.thesis import THESIS_SCENARIOS
from formation_env.suite.evaluate import write_atomic

#: (vehicle_weight, vehicle_safety_distance [m])
CASES = tuple((w, 0.5) for w in (3.0, 5.0, 7.0, 10.0, 30.0, 100.0)) + ((3.0, 0.65), (3.0, 0.7))
DEFAULT = fe.NASH_NSB_PRESETS["nash-nsb-all"]


def row(weight: float, distance: float) -> dict:
    params = dataclasses.replace(DEFAULT, vehicle_safety_distance=distance,
                                 nsb=dataclasses.replace(DEFAULT.nsb, vehicle_weight=weight))
    out = dict(weight=weight, distance=distance, reactivations=0, runs_with=0, jump=0.0, centres=float("inf"),
               contacts=0, recovered=0, runs=0)
    for sid in THESIS_SCENARIOS:
        sc = fe.get_scenario(sid)
        if sc.reference_policy != "nash-nsb-all":
            continue
        m = fe.simulate(sc, fe.NashNSBBCPolicy(sc, params=params)).metrics
        out["runs"] += 1
        out["reactivations"] += m["reactivations"]
        out["runs_with"] += m["reactivations"] > 0
        out["jump"] = max(out["jump"], m["max_command_jump"])
        out["centres"] = min(out["centres"], m["min_vehicle_clearance"] + 2 * sc.vehicle_radius)
        out["contacts"] += m["obstacle_collisions"] + m["vehicle_collisions"]
        out["recovered"] += m["formation_error_final"] < 0.05
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/results/pair_weight"))
    args = ap.parse_args(argv)
    rows = [row(w, d) for w, d in CASES]
    lines = [
        f"The default controller on the {rows[0]['runs']} thesis scenarios whose reference avoids with every "
        "vehicle, unperturbed, with the vehicle pairs' penalty weight `NSBParams.vehicle_weight` varied "
        "(default 100) and the distance asked between centres `vehicle_safety_distance` (default 0.5 m); "
        "made with `.venv/bin/python scripts/pair_weight.py`.",
        "",
        "| vehicle_weight | distance asked [m] | re-activations within 1 s (all runs) | runs with one | "
        "max jump [m/s²] | closest centres of two vehicles [m] | contacts | recovered (final < 5 cm) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(f"| {r['weight']:g} | {r['distance']:g} | {r['reactivations']} | "
                     f"{r['runs_with']} of {r['runs']} | {r['jump']:.2f} | {r['centres']:.3f} | {r['contacts']} | "
                     f"{r['recovered']} of {r['runs']} |")
    text = "\n".join(lines) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out / "pair_weight.md", text)
    print(text)


if __name__ == "__main__":
    main()

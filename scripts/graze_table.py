"""Fig. 7.21 without the graze: what keeps the small fast obstacle off the vehicles (README table).

    .venv/bin/python scripts/graze_table.py

``Formation-OncomingSmallObstacle-v0`` with every vehicle avoiding, seed 0: the default, the
switched layer of release 0.1, and both with a smaller margin or activation at the safety circle.
Prints a Markdown table: the least clearance between a vehicle's disc and the obstacle, the
vehicles in contact and the largest step of a command.
"""

from __future__ import annotations

import dataclasses

import formation_env as fe

SCENARIO = "Formation-OncomingSmallObstacle-v0"
ROWS = [   # (row, NashNSBParams changes, NSBParams changes)
    ("defaults (smooth layer)", {}, {}),
    ("switched layer (`NSBParams(activation=\"switched\")`)", {}, dict(activation="switched")),
    ("switched, activation at the safety circle only (`lookahead=0`)", {}, dict(activation="switched", lookahead=0.0)),
    ("margin 0.1 m instead of 0.6 m", dict(safety_margin=0.1), {}),
    ("margin 0.1 m, switched, no look-ahead", dict(safety_margin=0.1), dict(activation="switched", lookahead=0.0)),
]


def main() -> None:
    base = fe.NASH_NSB_PRESETS["nash-nsb-all"]
    sc = fe.get_scenario(SCENARIO)
    print(f"| `{SCENARIO}`, every vehicle avoiding | min clearance [m] | vehicles in contact | max jump [m/s²] |")
    print("|---|---:|---:|---:|")
    for name, changes, nsb in ROWS:
        params = dataclasses.replace(base, nsb=dataclasses.replace(base.nsb, **nsb), **changes)
        m = fe.simulate(sc, fe.NashNSBBCPolicy(sc, params=params)).metrics
        print(f"| {name} | {m['min_obstacle_clearance']:.3f} | {m['vehicles_in_contact']} | "
              f"{m['max_command_jump']:.2f} |")


if __name__ == "__main__":
    main()

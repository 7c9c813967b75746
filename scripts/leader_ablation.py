"""Leader mode's two choices the thesis does not make, switched one at a time (README table).

    .venv/bin/python scripts/leader_ablation.py

For thesis Figs. 7.2 (d = 3r) and 7.5 (d = r): the return law's natural frequency
omega = sqrt(leader_return_stiffness) and whether the shaped reference's acceleration is fed
forward to every vehicle. Prints a Markdown table: contacts, which vehicles touch, formation
error, leader tracking error; then Fig. 7.2 with smaller obstacles (the thesis's caveat).
"""

from __future__ import annotations

import dataclasses

import numpy as np

import formation_env as fe


def touching(res) -> list[int]:
    """Vehicles whose disc ever overlaps a present obstacle."""
    d = np.linalg.norm(res.p[:, :, None] - res.obs_p[:, None], axis=-1) - res.obs_r - res.scenario.vehicle_radius
    d = np.where(res.obs_present[:, None], d, np.inf)
    return [int(i) for i in np.flatnonzero((d < 0).any(axis=(0, 2)))]


def main() -> None:
    print("| scenario (preset) | ω [rad/s] | broadcast | vehicles in contact | who touches | "
          "formation RMS [m] | tracking peak [m] | max jump [m/s²] |")
    print("|---|---:|---|---:|---|---:|---:|---:|")
    for sid, preset in (("Formation-StaticObstacleLeader-v0", "nash-nsb-leader-3r"),
                        ("Formation-StaticObstacleLeaderTight-v0", "nash-nsb-leader-r")):
        sc = fe.get_scenario(sid)
        base = fe.NASH_NSB_PRESETS[preset]
        for omega, broadcast in ((0.1 ** 0.5, True), (0.6, True), (2.0, True), (0.1 ** 0.5, False)):
            params = dataclasses.replace(base, leader_return_stiffness=omega ** 2 if omega != 0.1 ** 0.5 else 0.1,
                                         broadcast_reference_acceleration=broadcast)
            res = fe.simulate(sc, fe.NashNSBBCPolicy(sc, params=params), seed=0)
            m = res.metrics
            who = ", ".join(map(str, touching(res))) or "none"
            print(f"| {sid} ({preset}) | {omega:.2f} | {'on' if broadcast else 'off'} | {m['vehicles_in_contact']} | "
                  f"{who} | {m['formation_error_rms']:.3f} | {m['tracking_error_peak']:.2f} | "
                  f"{m['max_command_jump']:.2f} |")
    # the thesis's caveat: d = 3r clears the back rows only if the obstacle is large against the spacing
    print("\n| Fig. 7.2's obstacle radius r [m] (d = 3r) | least clearance [m] | vehicles in contact |")
    print("|---:|---:|---:|")
    sc0 = fe.get_scenario("Formation-StaticObstacleLeader-v0")
    for r in (1.5, 1.0, 0.75):
        sc = dataclasses.replace(sc0, obstacles=(dataclasses.replace(sc0.obstacles[0], radius=r),))
        m = fe.simulate(sc, fe.make_policy("nash-nsb-leader-3r", sc), seed=0).metrics
        print(f"| {r:g} | {m['min_obstacle_clearance']:.3f} | {m['vehicles_in_contact']} |")


if __name__ == "__main__":
    main()

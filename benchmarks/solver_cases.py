"""Time the game solver on the hard cases: long horizons, small control weights, large weights.

    python benchmarks/solver_cases.py

One uncached solve each of the thesis's triangle game with one parameter changed (the issue's
cases: horizons up to 10^4 s, control weight down to 1e-6, leader or edge weights up to 1e6);
prints a Markdown table of the wall time, whether it solved (or the error), where the Riccati
solution settled and the largest gain entry.
"""

from __future__ import annotations

import time

import formation_env as fe

CASES = {
    "thesis (T = 10 s)": {},
    "T = 200 s": dict(horizon=200.0),
    "T = 10^3 s": dict(horizon=1e3),
    "T = 10^4 s": dict(horizon=1e4),
    "control weight 1e-3": dict(control_weight=1e-3),
    "control weight 1e-6": dict(control_weight=1e-6),
    "leader weight 1e4": dict(leader_weight=1e4),
    "leader weights g = h = 1e6": dict(leader_weight=1e6, leader_terminal_weight=1e6),
    "edge weights 1e6": dict(edges=1e6),
}


def main() -> None:
    print("| case | solve [s] | outcome | settled at T − t [s] | max gain |")
    print("|---|---:|---|---:|---:|")
    for name, kw in CASES.items():
        kw = dict(kw)
        f = fe.triangle(4, 1.0)
        if "edges" in kw:
            w = [kw.pop("edges")] * len(f.edges)
            f = fe.Formation(f.offsets, f.edges, running_weights=w, terminal_weights=w)
        T = kw.pop("horizon", 10.0)
        t0 = time.perf_counter()
        try:
            sol = fe.FormationGame(f, T, **kw).solve(use_cache=False)
            out = "solved"
            settled = "–" if sol.settled_at is None else f"{sol.settled_at:.1f}"
            gmax = f"{abs(sol.gain_axis).max():.4g}"
        except Exception as exc:  # noqa: BLE001 - the table reports what happened
            out, settled, gmax = f"{type(exc).__name__}", "–", "–"
        print(f"| {name} | {time.perf_counter() - t0:.2f} | {out} | {settled} | {gmax} |")


if __name__ == "__main__":
    main()

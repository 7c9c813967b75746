"""Time the receding-horizon gain of triangle formations (uncached), median of repeats.

    python benchmarks/gain_time.py [--rows 4 6] [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

from formation_env import FormationGame, triangle


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[4])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--horizon", type=float, default=10.0)
    args = ap.parse_args()
    print("| rows | vehicles | median solve [s] | min [s] | cond F(T) |")
    print("|---:|---:|---:|---:|---:|")
    for rows in args.rows:
        game = FormationGame(triangle(rows), args.horizon)
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            sol = game.solve(use_cache=False)
            times.append(time.perf_counter() - t0)
        print(f"| {rows} | {game.n_players} | {statistics.median(times):.3f} | {min(times):.3f} "
              f"| {sol.cond_F:.2e} |")


if __name__ == "__main__":
    main()

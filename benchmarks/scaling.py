"""How the gain computation and a step scale with the team size and the number of obstacles.

    python benchmarks/scaling.py [--rows 4 6 10 14] [--batch 1024] [--repeats 5] [--tables ...]

Prints four Markdown tables: gain computation time for triangles of the given rows
(uncached, median of repeats; one repeat above 60 vehicles), vector-env step time against N,
and against the number of obstacles K, each with random actions and with the reference
controller computing the actions (median over repeats of the mean over 20 calls), and one
whole compiled episode of the reference (``simulate``, seed 0, the encounter included) against
N (median over repeats). ``--tables`` picks some of them (``gain steps obstacles episodes``).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import formation_env as fe


def _median_time(fn, repeats: int, calls: int = 1) -> float:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        out.append((time.perf_counter() - t0) / calls)
    return statistics.median(out)


SWITCHED = fe.NashNSBParams(nsb=fe.NSBParams(activation="switched"))


def step_times(scenario, B: int, repeats: int) -> tuple[float, float, float]:
    """Seconds per vector-env step at batch B: random actions, the reference in the loop, and
    the reference with release 0.1's switched layer in the loop (the peer of the same run).

    Each on its own env from a fresh reset (a swarm scattered by random actions would
    keep the reference busy avoiding collisions).
    """
    f = scenario.formation
    envs = fe.FormationVectorEnv(B, scenario=scenario, reference_info=False)
    envs.reset(seed=0)
    act = np.random.default_rng(0).uniform(-1, 1, (B, f.n_vehicles, f.dim)).astype(np.float32)
    random = _median_time(lambda: envs.step(act), repeats, 20)
    out = [random]
    for params in (None, SWITCHED):
        envs = fe.FormationVectorEnv(B, scenario=scenario, reference_info=False)
        obs, _ = envs.reset(seed=0)
        policy = fe.NashNSBBCPolicy(scenario, params=params)
        box = [obs]

        def ref_step(envs=envs, policy=policy, box=box):
            box[0] = envs.step(policy(box[0]))[0]

        out.append(_median_time(ref_step, repeats, 20))
    return tuple(out)


TABLES = ("gain", "steps", "obstacles", "episodes")


def team_rows(args) -> list[int]:
    """Triangle rows of the teams the step and episode tables run (3 to 55 vehicles, up to ``--rows``)."""
    return [r for r in (2, 3, 4, 6, 8, 10) if r <= max(args.rows)]


def episode_time(scenario, repeats: int) -> tuple[float, int]:
    """Seconds of one compiled episode of the reference (seed 0), and its steps with a task in charge."""
    policy = fe.NashNSBBCPolicy(scenario)
    run = fe.simulate(scenario, policy, 0, compiled=True)          # compiled or loaded from the cache
    return (_median_time(lambda: fe.simulate(scenario, policy, 0, compiled=True), repeats),
            int(np.asarray(run.safety_active).any(axis=1).sum()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[4, 6, 10, 14])
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--tables", nargs="+", choices=TABLES, default=list(TABLES))
    args = ap.parse_args()
    base = fe.get_scenario("Formation-MovingObstacle-v0")
    if "gain" in args.tables:
        gain_table(args)
    if "steps" in args.tables:
        steps_table(args, base)
    if "obstacles" in args.tables:
        obstacles_table(args, base)
    if "episodes" in args.tables:
        episodes_table(args, base)


def gain_table(args) -> None:
    print("| triangle rows | vehicles | gain computation [s] | cond F(T) |\n|---:|---:|---:|---:|")
    for rows in args.rows:
        game = fe.FormationGame(fe.triangle(rows), 10.0)
        reps = args.repeats if game.n_players <= 60 else 1
        t = _median_time(lambda game=game: game.solve(use_cache=False), reps)
        print(f"| {rows} | {game.n_players} | {t:.3f} | {game.solve().cond_F:.1e} |")


def steps_table(args, base) -> None:
    print(f"\n| vehicles (1 obstacle) | step, random [ms] | step + reference [ms] | step + switched layer [ms] | "
          f"B = {args.batch} |\n|---:|---:|---:|---:|---|")
    for rows in team_rows(args):
        sc = fe.get_scenario(base.id, formation=fe.triangle(rows))
        r, ref, sw = step_times(sc, args.batch, args.repeats)
        print(f"| {sc.formation.n_vehicles} | {1e3 * r:.2f} | {1e3 * ref:.2f} | {1e3 * sw:.2f} | |")


def obstacles_table(args, base) -> None:
    print(f"\n| obstacles (10 vehicles) | step, random [ms] | step + reference [ms] | step + switched layer [ms] | "
          f"B = {args.batch} |\n|---:|---:|---:|---:|---|")
    for K in (0, 1, 4, 16, 64):
        obs = tuple(fe.Obstacle((8.0 + 2.0 * k, (-1) ** k * 2.5), 0.3, (-0.2, 0.0)) for k in range(K))
        sc = fe.get_scenario(base.id, obstacles=obs)
        r, ref, sw = step_times(sc, args.batch, args.repeats)
        print(f"| {K} | {1e3 * r:.2f} | {1e3 * ref:.2f} | {1e3 * sw:.2f} | |")


def episodes_table(args, base) -> None:
    print(f"\n| vehicles (1 obstacle) | one compiled episode of the reference [s] | steps with a task in charge | "
          f"{base.n_steps} steps |\n|---:|---:|---:|---|")
    for rows in team_rows(args):
        sc = fe.get_scenario(base.id, formation=fe.triangle(rows))
        t, active = episode_time(sc, args.repeats)
        print(f"| {sc.formation.n_vehicles} | {t:.4f} | {active} | |")


if __name__ == "__main__":
    main()

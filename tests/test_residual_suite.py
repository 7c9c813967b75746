"""scripts/residual_suite.py: scenarios with equal rows are counted once; the paired numbers are the rows'."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rliable")

SEEDS = [20000, 20001, 20002]
IDS = ["Formation-Free-v0", "Formation-StaticObstacleLeader-v0", "Formation-StaticObstacle-v0"]


def _rows(costs: dict) -> list[dict]:
    """Suite rows from {(policy, scenario, seed): Σ J_i}, the cost split evenly over ten players."""
    return [{"policy": p, "scenario": s, "seed": k, "cost_total": c, "player_costs": [c / 10] * 10,
             "obstacle_collisions": 0, "vehicle_collisions": 0} for (p, s, k), c in costs.items()]


def _costs(rng, policies, same=True) -> dict:
    out = {}
    for p in policies:
        for k in SEEDS:
            base = float(rng.uniform(10, 20))
            out[(p, IDS[0], k)] = float(rng.uniform(10, 20))
            out[(p, IDS[1], k)] = base
            out[(p, IDS[2], k)] = base if same else base + 1e-9
    return out


def test_equal_scenarios_are_grouped_and_unequal_ones_are_not(script):
    mod = script("residual_suite")
    policies = ["nash-nsb-all", "residual-s0", "residual-s1"]
    rows = _rows(_costs(np.random.default_rng(0), policies))
    assert mod.groups(rows, IDS) == [[IDS[0]], [IDS[1], IDS[2]]]
    rows = _rows(_costs(np.random.default_rng(0), policies, same=False))
    assert mod.groups(rows, IDS) == [[IDS[0]], [IDS[1]], [IDS[2]]]


def test_the_report_counts_a_duplicate_once_and_pairs_by_episode(script):
    mod = script("residual_suite")
    runs = [Path("runs/residual_random-seed0"), Path("runs/residual_random-seed1")]
    policies = ["nash-nsb-all", "zero", "nash", "residual-s0", "untrained-s0", "residual-s1", "untrained-s1"]
    costs = _costs(np.random.default_rng(1), policies)
    text = mod.report(_rows(costs), runs, IDS, SEEDS, "Formation-RandomObstacles-v0")
    assert f"Counted once (equal rows for every policy and seed): {IDS[1]} = {IDS[2]}." in text
    assert "all 2 distinct (2) | 6 |" in text            # 2 scenarios × 3 episodes, not 3 × 3
    for sid in (IDS[0], IDS[1]):
        diff = np.mean([costs[(f"residual-s{r}", sid, k)] - costs[("nash-nsb-all", sid, k)]
                        for r in (0, 1) for k in SEEDS])
        line = next(x for x in text.splitlines() if x.startswith(f"| {sid}"))
        assert line.split(" | ")[5].startswith(f"{diff:+.3g} [")

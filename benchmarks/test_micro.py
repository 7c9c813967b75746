"""Micro-benchmarks of the core step, the controller and the gain (pytest-benchmark).

Not part of the default test run (``testpaths = tests``); run them with

    .venv/bin/python -m pytest benchmarks/test_micro.py --benchmark-only

They time and report; they assert nothing about speed (these machines are noisy).
"""

import numpy as np
import pytest

import formation_env as fe
from formation_env.sim.core import BatchCore

SC = fe.get_scenario("Formation-MovingObstacle-v0")


@pytest.mark.parametrize("B", [1, 4096])
def test_core_step(benchmark, B):
    core = BatchCore(SC, B)
    core.reset(seeds=list(range(B)))
    u = np.random.default_rng(0).uniform(-1, 1, (B, 10, 2))

    def step():
        core.running_costs(u)
        core.step(u)
        core.clearances()
        return core.state()

    benchmark(step)


@pytest.mark.parametrize("B", [1, 4096])
def test_reference_controller(benchmark, B):
    core = BatchCore(SC, B)
    core.reset(seeds=list(range(B)))
    state = core.state()
    policy = fe.NashNSBBCPolicy(SC)
    benchmark(policy, state)


def test_gain_triangle_10(benchmark):
    game = fe.FormationGame(fe.triangle(4), 10.0)
    benchmark(lambda: game.solve(use_cache=False))


def test_pettingzoo_step(benchmark):
    env = fe.parallel_env(SC.id, reference_info=False)
    env.reset(seed=0)
    actions = {a: np.zeros(2, np.float32) for a in env.possible_agents}

    def step():
        if not env.agents:
            env.reset()
        env.step(actions)

    benchmark(step)

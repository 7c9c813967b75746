"""A batch of seeds (``simulate_batch``, the suite's tasks) gives each seed's episode bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import formation_env as fe
from formation_env.suite.episode import Perturbation, episode, episodes, result_fields, run_episode, run_episodes

SEEDS = (3, 11)
#: every built-in policy that needs no model file
POLICIES = ("nash-nsb-all", "nash-nsb-thesis", "nash-nsb-leader-r", "nash", "zero", "random", "consensus-apf",
            "nash-cbf")
ARRAYS = ("p", "v", "p_d", "u", "u_nominal", "safety_active", "saturated", "obs_p", "obs_present", "obs_r",
          "task_active", "player_costs")


def _same_run(a, b, what):
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and np.array_equal(x, y), f"{what}: {name} differs"
    assert repr(a.metrics) == repr(b.metrics), what
    assert a.scenario == b.scenario or repr(a.scenario) == repr(b.scenario), what


@pytest.mark.parametrize("scenario_id", fe.list_scenarios())
def test_a_batch_of_seeds_equals_each_seed_alone(scenario_id):
    """Every built-in policy on every scenario: the suite's batch against one episode per seed."""
    pert = Perturbation()
    for spec in POLICIES:
        def factory(sc, s, spec=spec):
            return fe.make_policy(spec, sc, s)

        batch = run_episodes(spec, factory, scenario_id, SEEDS, pert)
        for seed, (row, res) in zip(SEEDS, batch, strict=True):
            alone_row, alone = run_episode(spec, factory, scenario_id, seed, pert)
            assert result_fields(row) == result_fields(alone_row), (spec, seed)
            _same_run(res, alone, f"{spec} seed {seed}")


def test_shared_and_per_row_policies_agree():
    """One reference for the batch, or one per row called on its row: the same episodes."""
    sc = fe.get_scenario("Formation-RandomObstacles-v0")
    seeds = [0, 1, 2]
    # the array loop both ways (rows with their own policies always step it; the kernel: test_compiled)
    shared = fe.simulate_batch(sc, fe.make_policy("nash-nsb-all", sc), seeds, compiled=False)
    own = fe.simulate_batch(sc, [fe.make_policy("nash-nsb-all", sc) for _ in seeds], seeds)
    for a, b, s in zip(shared, own, seeds, strict=True):
        _same_run(a, b, f"seed {s}")
        _same_run(a, fe.simulate(sc, fe.make_policy("nash-nsb-all", sc), seed=s, compiled=False), f"simulate seed {s}")
    # the random draws differ between seeds: the batch really ran each seed's own
    assert not np.array_equal(shared[0].obs_p, shared[1].obs_p)


def test_the_batch_is_the_rows_own_scenarios():
    """Rows of one batch on their perturbed scenarios: each row sees its own obstacles."""
    base = fe.get_scenario("Formation-StaticObstacle-v0")
    scs = [Perturbation(obstacle_shift=1.0).apply(base, s) for s in (0, 1)]
    res = fe.simulate_batch(scs, fe.make_policy("nash-nsb-all", base), [0, 1])
    for r, sc in zip(res, scs, strict=True):
        np.testing.assert_array_equal(r.obs_p[0, 0], sc.obstacles[0].center)


def test_a_batch_refuses_rows_of_another_task():
    base = fe.get_scenario("Formation-StaticObstacle-v0")
    pol = fe.make_policy("nash-nsb-all", base)
    slower = dataclasses.replace(base, u_max=5.0)
    with pytest.raises(fe.InvalidArgumentError, match="'u_max'"):
        fe.simulate_batch([base, slower], pol, [0, 1])
    other = fe.get_scenario("Formation-TwoObstaclesInLine-v0")
    with pytest.raises(fe.InvalidArgumentError, match="obstacle slots"):
        fe.simulate_batch([base, other], pol, [0, 1])
    with pytest.raises(fe.InvalidArgumentError, match="2 scenarios for 3 seeds"):
        fe.simulate_batch([base, base], pol, [0, 1, 2])
    with pytest.raises(fe.InvalidArgumentError, match="1 policies for 2 seeds"):
        fe.simulate_batch(base, [pol], [0, 1])
    with pytest.raises(fe.InvalidArgumentError, match="seeds is empty"):
        fe.simulate_batch(base, pol, [])
    with pytest.raises(fe.InvalidArgumentError, match="sequence of seeds"):
        fe.simulate_batch(base, pol, 3)
    with pytest.raises(fe.InvalidArgumentError, match="safety tasks differently"):
        fe.simulate_batch(base, [pol, fe.make_policy("zero", base)], [0, 1])


def test_episodes_by_name_equal_episode_by_name():
    rows = episodes("nash", "Formation-MovingObstacle-v0", [0, 5])
    for seed, row in zip((0, 5), rows, strict=True):
        assert result_fields(row) == result_fields(episode("nash", "Formation-MovingObstacle-v0", seed))
    with pytest.raises(fe.InvalidArgumentError, match="seeds is empty"):
        episodes("nash", "Formation-MovingObstacle-v0", [])
    with pytest.raises(fe.InvalidArgumentError, match="seed must be an int"):
        episodes("nash", "Formation-MovingObstacle-v0", [0, -1])


def test_the_switched_layer_gives_a_row_the_same_command_alone_and_in_a_batch():
    """Rows whose stacked tasks are solved by a pseudo-inverse, in a batch padded wider than they are.

    The switched layer pads every row's candidate tasks to the widest row of the call; the
    pseudo-inverse of a zero-padded matrix differs from the unpadded one in rounding, so it is
    taken on each row's own tasks (without that, this test fails: rows differ in the last bits).
    """
    base = fe.get_scenario("Formation-RandomObstacles-v0")
    dense = dataclasses.replace(base, id="Formation-RandomObstaclesDenseTest-v0",
                                random_obstacles=fe.RandomObstacles(count=6, gap=1.0))
    params = fe.NashNSBParams(nsb=fe.NSBParams(activation="switched"))
    seeds = list(range(8))
    scs = [Perturbation().apply(dense, s) for s in seeds]
    batch = fe.simulate_batch(scs, fe.NashNSBBCPolicy(scs[0], params=params), seeds)
    for s in (0, 2, 6):
        _same_run(batch[s], fe.simulate(scs[s], fe.NashNSBBCPolicy(scs[s], params=params), seed=s), f"seed {s}")

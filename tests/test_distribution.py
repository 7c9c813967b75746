"""train.distribution: which scenarios lie inside a training scenario's distribution, and why not."""

import dataclasses

import numpy as np

import formation_env as fe
from formation_env.suite.episode import Perturbation
from train.distribution import outside, table

RANDOM = "Formation-RandomObstacles-v0"


def test_every_draw_of_the_training_scenario_lies_inside_it():
    sc = fe.get_scenario(RANDOM)
    for seed in range(40):                                   # second route: its own draws, as fixed tasks
        drawn = sc.realize(np.random.default_rng(seed))
        assert outside(RANDOM, drawn) == [], seed


def test_what_lies_outside_is_named():
    assert outside(RANDOM, RANDOM) == []
    assert outside(RANDOM, "Formation-StaticObstacle-v0") == ["obstacle 0: radius 1.5 m outside (0.3, 1.0)"]
    assert outside(RANDOM, "Formation-MovingObstacle-v0") == ["obstacle 0: speed 1 m/s outside (0.2, 0.8)"]
    assert outside(RANDOM, "Formation-Free-v0") == ["initial noise 0.5 m (trained on 0)"]
    # the suite's perturbation starts every team off its slots: no suite episode is inside
    assert "initial noise 0.2 m (trained on 0)" in outside(RANDOM, RANDOM, Perturbation())
    wider = dataclasses.replace(fe.get_scenario(RANDOM), random_obstacles=fe.RandomObstacles(count=6))
    assert outside(RANDOM, wider) == ["6 random obstacles (trained on 4)"]
    other = dataclasses.replace(fe.get_scenario(RANDOM), dt=0.05)
    assert outside(RANDOM, other) == ["dt 0.05 (trained on 0.1)"]


def test_a_fixed_training_task_contains_only_itself():
    sid = "Formation-MovingObstacle-v0"
    assert outside(sid, sid) == []
    assert outside(sid, "Formation-CrossingObstacle-v0") == ["other obstacles than the training scenario's fixed ones"]
    assert outside(sid, sid, Perturbation(position=0.0)) == ["other obstacles than the training scenario's fixed ones"]


def test_the_table_covers_every_registered_scenario():
    text = table(RANDOM)
    assert all(f"| {sid} |" in text for sid in fe.list_scenarios())

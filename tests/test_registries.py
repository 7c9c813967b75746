"""One registry per kind, one step pipeline, and the policy interface every controller implements."""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formation_env as fe
from formation_env.cli import main

NEW_ID = "Formation-TestWideLine-v3"


@pytest.fixture(scope="module")
def new_scenario():
    """A scenario built here (a line of 5, one static obstacle, 8 s) and registered once."""
    if NEW_ID not in fe.list_scenarios():
        fe.register(fe.Scenario(id=NEW_ID, formation=fe.line(5, 1.5), reference=fe.StraightLine((0, 0), (1, 0)),
                                obstacles=(fe.Obstacle((6.0, 2.0), 0.5),), duration=8.0,
                                reference_policy="nash-nsb-all", description="a test scenario"))
    return fe.get_scenario(NEW_ID)


def test_a_registered_scenario_works_in_every_front_end(new_scenario, tmp_path, capsys):
    sc = new_scenario
    env = gym.make(NEW_ID)
    obs, _ = env.reset(seed=0)
    assert env.unwrapped.scenario is sc and env.spec.max_episode_steps == sc.n_steps == 80
    assert env.action_space.shape == (5, 2)
    env.step(env.action_space.sample())
    venv = gym.make_vec(NEW_ID, num_envs=3, vectorization_mode="vector_entry_point")
    states, _ = venv.reset(seed=0)
    np.testing.assert_array_equal(states[0], obs)
    pz = fe.parallel_env(NEW_ID)
    pz.reset(seed=0)
    assert pz.possible_agents == [f"vehicle_{i}" for i in range(5)]
    res = fe.simulate(NEW_ID, fe.make_policy("nash-nsb-all", sc), seed=0)
    assert res.p.shape == (81, 5, 2) and res.metrics["obstacle_collisions"] == 0
    assert main(["run", NEW_ID, "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / f"{NEW_ID}_all_metrics.json").read_text())
    assert metrics["id"] == NEW_ID and NEW_ID in capsys.readouterr().out


def test_scenario_ids_are_parsed_as_gymnasium_parses_them():
    base = fe.get_scenario("Formation-Free-v0")
    for bad, match in [("Formation-Free", "needs a version"), ("Formation Free-v0", "not a Gymnasium ID"),
                       ("Formation-Free-v0", "already registered"), ("CartPole-v1", "already registered")]:
        with pytest.raises(fe.InvalidArgumentError, match=match):
            fe.register(dataclasses.replace(base, id=bad))
    # a namespaced ID is a Gymnasium ID too
    ns = fe.register(dataclasses.replace(base, id="mylab/Formation-Free-v1", duration=2.0))
    assert gym.make("mylab/Formation-Free-v1").unwrapped.scenario is ns


def test_simulate_and_the_pettingzoo_env_are_one_pipeline():
    """The same policy and seed give the same trajectory and the same costs through both."""
    sid = "Formation-MovingObstacle-v0"
    sc = fe.get_scenario(sid)
    res = fe.simulate(sc, fe.NashNSBBCPolicy(sc), seed=3, compiled=False)  # the array loop (the kernel: test_compiled)
    env = fe.parallel_env(sid, reference_info=False, collision_penalty=0.0)
    env.reset(seed=3)
    policy = fe.NashNSBBCPolicy(sc)
    costs = np.zeros(10)
    for k in range(sc.n_steps):
        np.testing.assert_array_equal(env.state()[:40].reshape(10, 2, 2)[:, 0], res.p[k])
        u = policy(env.state())
        np.testing.assert_array_equal(u, res.u[k])
        _, rew, _, trunc, _ = env.step({a: u[int(a.split("_")[1])] for a in env.agents})
        costs -= np.array([rew[f"vehicle_{i}"] for i in range(10)])
    assert all(trunc.values())
    np.testing.assert_array_equal(costs, res.player_costs)


def test_policy_registry_specs():
    sc = fe.get_scenario("Formation-Free-v0")
    assert fe.list_policies()[:4] == ["nash-nsb-all", "nash-nsb-leader-3r", "nash-nsb-leader-r", "nash"]
    assert {"consensus-apf", "nash-cbf", "zero", "random", "sb3"} <= set(fe.list_policies())   # entry points
    assert fe.make_policy("mine=zero", sc).name == "mine"
    assert fe.control.parse_policy_spec("a=sb3:x/model.zip") == ("a", "sb3", "x/model.zip")
    for bad, err in [("", fe.InvalidArgumentError), ("=zero", fe.InvalidArgumentError),
                     ("zero:3", fe.InvalidArgumentError), ("sb3", fe.InvalidArgumentError),
                     ("zeroo", fe.UnknownPolicyError)]:
        with pytest.raises(err):
            fe.make_policy(bad, sc)
    with pytest.raises(fe.UnknownPolicyError, match="Did you mean 'zero'"):
        fe.make_policy("zeroo", sc)

    class Half(fe.Policy):
        def _act(self, states):
            u = np.full((len(states), self.layout.n, self.layout.m), 0.5)
            none = np.zeros(u.shape[:2], bool)
            return fe.PolicyStep(u=u, u_nominal=u, safety_active=none, saturated=none)

    fe.register_policy("test-half", lambda scenario, seed: Half(scenario), "a test policy")
    with pytest.raises(fe.InvalidArgumentError, match="already registered"):
        fe.register_policy("test-half", lambda scenario, seed: Half(scenario))
    res = fe.simulate(sc, fe.make_policy("test-half", sc))
    assert res.policy == "test-half" and np.all(res.u == 0.5)
    fe.register_policy("test-not-a-policy", lambda scenario, seed: (lambda s: 0))
    with pytest.raises(TypeError, match="not a formation_env.Policy"):
        fe.make_policy("test-not-a-policy", sc)


def test_a_policy_is_refused_on_a_scenario_it_was_not_built_for():
    sc = fe.get_scenario("Formation-MovingObstacle-v0")
    pol = fe.NashNSBBCPolicy(sc)
    for other, match in [(fe.get_scenario("Formation-MovingObstacle-v0", dt=0.05), "dt 0.1 vs 0.05"),
                         (fe.get_scenario("Formation-MovingObstacle-v0", u_max=5.0), "u_max 10.0 vs 5.0"),
                         (fe.get_scenario("Formation-MovingObstacle-v0", formation=fe.line(10, 1.0)), "team"),
                         (fe.get_scenario("Formation-TwoObstaclesInLine-v0"), "obstacle slots 1 vs 2")]:
        with pytest.raises(fe.PolicyMismatchError, match=match):
            fe.simulate(other, pol)
        with pytest.raises(fe.PolicyMismatchError, match=match):
            fe.parallel_env(other, reference=pol)
    # the same task with other obstacle positions is fine (a perturbed scenario)
    moved = fe.get_scenario("Formation-MovingObstacle-v0", obstacles=(fe.Obstacle((30.0, 0.0), 0.4, (-1, 0)),))
    fe.simulate(moved, pol)


def test_environments_are_handed_their_reference():
    sid = "Formation-StaticObstacleLeader-v0"
    sc = fe.get_scenario(sid)
    assert "reference_action" not in fe.parallel_env(sid).reset(seed=0)[1]["vehicle_0"]   # not asked for: not paid
    pz = fe.parallel_env(sid, reference_info=True)
    _, infos = pz.reset(seed=0)
    np.testing.assert_array_equal(infos["vehicle_0"]["reference_action"],
                                  fe.make_policy("nash-nsb-leader-3r", sc)(pz.state())[0])   # the scenario's preset
    pytest.importorskip("daqp")
    env = gym.make(sid, action_mode="residual", reference="nash-cbf")
    obs, info = env.reset(seed=0)
    cbf = fe.make_policy("nash-cbf", sc)
    np.testing.assert_allclose(info["reference_action"], cbf(obs), atol=1e-9)
    obs, *_ = env.step(np.zeros((10, 2), np.float32))               # a zero residual applies the CBF command
    ref = fe.parallel_env(sid, reference=fe.NashNSBBCPolicy(sc, avoid="all"))
    _, infos = ref.reset(seed=0)
    assert "reference_safety_active" in infos["vehicle_0"]
    with pytest.raises(fe.InvalidArgumentError, match="not both"):
        fe.parallel_env(sid, reference="nash", reference_avoid="all")
    with pytest.raises(TypeError, match="reference must be"):
        fe.parallel_env(sid, reference=3)


def test_reset_options_are_refused_and_steps_need_a_reset():
    sid = "Formation-Free-v0"
    for env in (gym.make(sid).unwrapped, fe.FormationVectorEnv(2, scenario=sid)):
        env.reset(seed=0, options={})
        with pytest.raises(fe.InvalidArgumentError, match="takes no options.*'speed'"):
            env.reset(seed=0, options={"speed": 2})
    # PettingZoo's parallel_api_test resets with {"options": 1} and needs it accepted: a warning
    pz = fe.parallel_env(sid)
    with pytest.warns(UserWarning, match="takes no options.*'speed'.*ignored"):
        pz.reset(seed=0, options={"speed": 2})
    env = gym.make(sid).unwrapped
    with pytest.raises(fe.InvalidArgumentError, match="before reset"):
        env.step(np.zeros((10, 2)))
    venv = fe.FormationVectorEnv(2, scenario=sid)
    with pytest.raises(fe.InvalidArgumentError, match="before reset"):
        venv.step(np.zeros((2, 10, 2)))


def test_safety_circles_come_from_one_rule():
    sc = fe.get_scenario("Formation-StaticObstacleLeader-v0")
    r = np.array([1.5])
    preset = fe.NASH_NSB_PRESETS["nash-nsb-leader-3r"]
    res = fe.simulate(sc, fe.make_policy("nash-nsb-leader-3r", sc))
    np.testing.assert_array_equal(res.safety_radius, preset.safety_radius(r))
    env = fe.parallel_env(sc, reference_info=False)                    # no reference running: the preset's
    np.testing.assert_array_equal(env._ep.safety_radius(r), preset.safety_radius(r))
    assert fe.simulate(sc, fe.make_policy("zero", sc)).safety_radius is None


def test_the_old_signal_names_still_read():
    sc = fe.get_scenario("Formation-MovingObstacle-v0")
    res = fe.simulate(sc, fe.make_policy("nash-nsb-all", sc))
    assert res.u_nash is res.u_nominal and res.nsb_active is res.safety_active and res.safety_active.any()
    env = fe.parallel_env(sc)
    env.reset(seed=0)
    step = fe.NashNSBBCPolicy(sc).act(env.state())
    assert step.u_nash is step.u_nominal and step.nsb_active is step.safety_active


@settings(max_examples=200, deadline=None)
@given(spec=st.text(alphabet="ab=:-/ .x", max_size=12))
def test_any_spec_string_is_made_or_refused_with_the_packages_error(spec):
    sc = fe.get_scenario("Formation-Free-v0")
    try:
        fe.make_policy(spec, sc)
    except (fe.InvalidArgumentError, fe.UnknownPolicyError):
        pass

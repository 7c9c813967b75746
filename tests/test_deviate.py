"""Deviate mode: one vehicle learns while the others run the reference (exploitability by RL)."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import formation_env as fe  # noqa: E402
from train.adapters import FormationSB3VecEnv  # noqa: E402
from train.held_out import reference_score  # noqa: E402
from train.policies import TrainedPolicy  # noqa: E402
from train.run import TrainConfig, train  # noqa: E402

SID = "Formation-MovingObstacle-v0"


def _pair(deviator, seed=2, B=3, **kw):
    dev = FormationSB3VecEnv(SID, B, mode="deviate", deviator=deviator, seed=seed, **kw)
    res = FormationSB3VecEnv(SID, B, mode="residual", seed=seed, **kw)
    return dev, res


@pytest.mark.parametrize("deviator", [0, 4, 9])
def test_a_deviation_is_a_residual_of_one_vehicle_and_pays_only_that_vehicle(deviator):
    """Second route: residual mode with every other vehicle's correction zero gives the same bits."""
    dev, res = _pair(deviator)
    o_dev, o_res = dev.reset(), res.reset()
    N, m, d = dev.N, dev.m, dev._ep.obs_layout.dim
    rng = np.random.default_rng(deviator)
    assert dev.action_space.shape == (m,) and dev.observation_space.shape == (d + m,)
    for _ in range(60):
        own = np.column_stack([o_res[:, deviator * d:(deviator + 1) * d],          # its local observation
                               o_res[:, N * d + deviator * m:N * d + (deviator + 1) * m]])   # its reference command
        np.testing.assert_array_equal(o_dev, own)
        a = rng.uniform(-1, 1, (dev.B, m)).astype(np.float32)
        full = np.zeros((res.B, N * m), np.float32)
        full[:, deviator * m:(deviator + 1) * m] = a
        o_dev, r_dev, done_dev, _ = dev.step(a)
        o_res, _, done_res, _ = res.step(full)
        np.testing.assert_array_equal(dev.step_rewards, res.step_rewards)
        np.testing.assert_array_equal(r_dev, dev.step_rewards[:, deviator].astype(np.float32))
        np.testing.assert_array_equal(done_dev, done_res)


def test_the_others_run_the_reference_and_the_deviator_its_correction():
    dev = FormationSB3VecEnv(SID, 2, mode="deviate", deviator=3, seed=0, residual_scale=0.5)
    dev.reset()
    before = dev._ep.infos["reference_action"].copy()
    a = np.array([[0.2, -0.4], [1.0, 1.0]], np.float32)
    dev.step(a)
    applied = dev.step_infos["applied_action"]
    np.testing.assert_array_equal(np.delete(applied, 3, axis=1), np.delete(before, 3, axis=1))
    want = np.clip(before[:, 3] + 0.5 * a.astype(np.float64), -dev.scenario.u_max, dev.scenario.u_max)
    np.testing.assert_array_equal(applied[:, 3], want)


def test_the_residual_cost_is_the_deviators_alone():
    free, paid = (FormationSB3VecEnv(SID, 2, mode="deviate", deviator=1, seed=1, residual_cost=c) for c in (0.0, 2.0))
    free.reset(), paid.reset()
    a = np.array([[0.3, -0.1], [-1.0, 0.5]], np.float32)
    r1, r2 = free.step(a)[1], paid.step(a)[1]
    delta = a.astype(np.float64) * free.scale
    np.testing.assert_allclose(r1 - r2, 2.0 * free.scenario.dt * np.sum(delta ** 2, axis=1), rtol=1e-5)


def test_the_deviators_held_out_cost_is_its_simulated_j_i():
    """The eval row's deviator_cost against a second route: simulate_batch's player_costs."""
    seeds = [10_000, 10_001, 10_002]
    env = FormationSB3VecEnv(SID, len(seeds), mode="deviate", deviator=4, seed=0, reset_seeds=seeds)
    score = reference_score(env)
    sc = fe.get_scenario(SID)
    runs = fe.simulate_batch(sc, fe.make_policy(sc.reference_policy, sc), seeds)
    J = np.array([r.player_costs for r in runs])
    np.testing.assert_allclose(score["deviator_cost"], J[:, 4].mean(), rtol=1e-10)
    np.testing.assert_allclose(score["game_cost"], J.sum(axis=1).mean(), rtol=1e-10)


def test_bad_deviators_are_refused_with_what_was_expected():
    with pytest.raises(fe.InvalidArgumentError, match="deviator"):
        FormationSB3VecEnv(SID, 1, mode="deviate")
    with pytest.raises(fe.InvalidArgumentError, match="deviator"):
        FormationSB3VecEnv(SID, 1, mode="residual", deviator=2)
    with pytest.raises(fe.InvalidArgumentError, match="<= 9"):
        FormationSB3VecEnv(SID, 1, mode="deviate", deviator=10)
    with pytest.raises(fe.ArgumentTypeError, match="deviator"):
        FormationSB3VecEnv(SID, 1, mode="deviate", deviator=1.0)
    with pytest.raises(fe.InvalidArgumentError, match="local"):
        FormationSB3VecEnv(SID, 1, mode="deviate", deviator=1, observation="state")
    with pytest.raises(fe.InvalidArgumentError, match="deviator"):
        TrainConfig(scenario=SID, mode="deviate")
    with pytest.raises(fe.InvalidArgumentError, match="deviator"):
        TrainConfig(scenario=SID, mode="joint", deviator=0)
    with pytest.raises(fe.InvalidArgumentError, match="<= 9"):
        TrainConfig(scenario=SID, mode="deviate", deviator=12)
    with pytest.raises(fe.InvalidArgumentError, match="behaviour cloning"):
        TrainConfig(scenario=SID, mode="deviate", deviator=0, bc_samples=10)
    with pytest.raises(fe.FormationEnvError, match="no-such-policy"):
        TrainConfig(scenario=SID, mode="deviate", deviator=0, reference="no-such-policy")


def test_a_deviate_run_trains_evaluates_and_acts_as_in_training(tmp_path):
    cfg = TrainConfig(scenario=SID, mode="deviate", deviator=9, reference="coop-nsb", num_envs=2, total_steps=128,
                      eval_every=64, checkpoint_every=64, eval_seeds=[10_000, 10_001], residual_cost=0.0,
                      residual_scale=0.5, algo_kwargs={"n_steps": 32, "batch_size": 64})
    run = tmp_path / "run"
    train(cfg, run, progress=False)
    meta = json.loads((run / "meta.json").read_text())
    assert meta["mode"] == "deviate" and meta["deviator"] == 9 and meta["reference"] == "coop-nsb"
    header = (run / "eval.csv").read_text().splitlines()[0].split(",")
    assert "deviator_cost" in header
    assert "deviator_cost" in json.loads((run / "reference.json").read_text())
    sc = fe.get_scenario(SID)
    policy = TrainedPolicy(sc, run / "model.zip")
    assert policy.name == "sb3-ppo-deviate-9"
    # what it rebuilds from the state is the adapter's observation, and it moves the deviator only
    venv = FormationSB3VecEnv(SID, 1, mode="deviate", deviator=9, seed=3, reference="coop-nsb")
    obs = venv.reset()
    state = venv.states()
    step = policy.act(state)
    coop = fe.make_policy("coop-nsb", sc)
    np.testing.assert_array_equal(step.u_nominal, coop(state))
    np.testing.assert_array_equal(step.u[:, :9], coop(state)[:, :9])
    act, _ = policy.model.predict(policy._normalize(obs), deterministic=True)
    np.testing.assert_array_equal(step.u[:, 9], np.clip(coop(state)[:, 9] + 0.5 * np.asarray(act, float),
                                                        -sc.u_max, sc.u_max))


def test_a_team_observing_deviator_sees_its_copys_state_in_the_teams_frame(tmp_path):
    from train.features import critic_features

    local = FormationSB3VecEnv(SID, 2, mode="deviate", deviator=5, seed=4)
    team = FormationSB3VecEnv(SID, 2, mode="deviate", deviator=5, seed=4, observation="team")
    o_local, o_team = local.reset(), team.reset()
    feats = critic_features(team.states(), team._ep.core.layout, team.scenario.formation.leader)[5::10]
    np.testing.assert_array_equal(o_team, np.concatenate([o_local, feats], axis=1))
    assert team.observation_space.shape == (o_team.shape[1],)
    with pytest.raises(fe.InvalidArgumentError, match="observation"):
        FormationSB3VecEnv(SID, 1, mode="joint", observation="team")
    with pytest.raises(fe.InvalidArgumentError, match="observation"):
        TrainConfig(scenario=SID, mode="joint", observation="team")
    with pytest.raises(fe.InvalidArgumentError, match="observation"):
        TrainConfig(scenario=SID, mode="deviate", deviator=1, observation="state")
    cfg = TrainConfig(scenario=SID, mode="deviate", deviator=5, observation="team", num_envs=2, total_steps=64,
                      eval_every=64, checkpoint_every=64, eval_seeds=[10_000], algo_kwargs={"n_steps": 32,
                                                                                           "batch_size": 64})
    train(cfg, tmp_path / "run", progress=False)
    policy = TrainedPolicy(fe.get_scenario(SID), tmp_path / "run" / "model.zip")
    venv = FormationSB3VecEnv(SID, 1, mode="deviate", deviator=5, seed=3, observation="team")
    obs = venv.reset()
    state = venv.states()
    act, _ = policy.model.predict(policy._normalize(obs), deterministic=True)
    sc = fe.get_scenario(SID)
    ref = fe.make_policy(sc.reference_policy, sc)(state)
    np.testing.assert_array_equal(policy.act(state).u[:, 5], np.clip(ref[:, 5] + 2.0 * np.asarray(act, float),
                                                                      -sc.u_max, sc.u_max))

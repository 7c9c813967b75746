"""The unit of a learner's action (train.action_units): chosen from the reference, applied exactly."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import formation_env as fe  # noqa: E402
from formation_env.sim.core import ACTION_SLACK  # noqa: E402
from train import action_units  # noqa: E402
from train.adapters import FormationSB3VecEnv  # noqa: E402
from train.run import TrainConfig, train  # noqa: E402

SID = "Formation-MovingObstacle-v0"


def test_the_reference_unit_is_the_99th_percentile_of_the_references_commands():
    # second route: each seed's episode alone through simulate (the unit is taken from one batch)
    u = [fe.simulate(SID, fe.make_policy("nash-nsb-all", SID), seed=s).u for s in range(3, 3 + 8)]
    want = np.percentile(np.abs(np.stack(u)), 99)
    assert action_units.resolve("reference", SID, seed=3) == pytest.approx(want, rel=1e-12)
    assert action_units.resolve("u_max", SID) == fe.get_scenario(SID).u_max == 10.0
    assert action_units.resolve(0.25, SID) == 0.25
    # the audit's point: the reference's large commands are a small part of the actuator bound
    assert action_units.resolve("reference", SID) < 0.5 * fe.get_scenario(SID).u_max


def test_the_effort_unit_is_the_size_above_which_half_the_references_effort_lies():
    u = np.abs(np.stack([fe.simulate("Formation-Free-v0", fe.make_policy("nash-nsb-all", "Formation-Free-v0"),
                                     seed=s).u for s in range(8)])).ravel()
    q = action_units.resolve("effort", "Formation-Free-v0")
    total = (u * u).sum()
    # the weighted median's defining property, from the episodes one by one
    assert (u[u < q] ** 2).sum() < 0.5 * total <= (u[u <= q] ** 2).sum()
    # on Free the reference's cost lies in its first second's few large commands
    assert q > 3 * action_units.resolve("reference", "Formation-Free-v0")


@pytest.mark.parametrize("mode", ["joint", "shared"])
def test_one_action_unit_is_action_scale_metres_per_second_squared(mode):
    s, u_max = 0.4, 10.0
    unit = FormationSB3VecEnv(SID, 2, mode=mode, seed=5, action_scale=s)
    old = FormationSB3VecEnv(SID, 2, mode=mode, seed=5)
    assert unit.action_space.high.max() == pytest.approx(u_max / s) and old.action_space.high.max() == 1.0
    o1, o2 = unit.reset(), old.reset()
    a = np.random.default_rng(1).uniform(-3, 3, (unit.num_envs,) + unit.action_space.shape).astype(np.float32)
    for _ in range(5):
        o1, r1, _, _ = unit.step(a)
        o2, r2, _, _ = old.step((a.astype(np.float64) * s / u_max).astype(np.float32))
        np.testing.assert_allclose(unit.step_infos["applied_action"].reshape(a.shape), s * a.astype(np.float64),
                                   rtol=1e-15)
        np.testing.assert_allclose(r1, r2, rtol=1e-5)
        np.testing.assert_allclose(o1, o2, rtol=1e-5, atol=1e-6)


def test_the_box_still_reaches_the_actuator_bound():
    env = FormationSB3VecEnv(SID, 2, mode="joint", seed=0, action_scale=0.37)
    env.reset()
    top = np.tile(env.action_space.high, (2, 1))          # float32, rounded: within the core's slack
    env.step(top)
    applied = env.step_infos["applied_action"]
    assert np.abs(applied).max() <= 10.0 * (1 + ACTION_SLACK)
    np.testing.assert_allclose(applied, 10.0, rtol=1e-6)


def test_the_references_actions_are_given_in_action_units():
    env = FormationSB3VecEnv(SID, 3, mode="shared", seed=2, action_scale=0.3, reference_info=True)
    env.reset()
    for _ in range(30):
        ref, want = env.reference_actions(), env._ep.infos["reference_action"].copy()
        np.testing.assert_allclose(ref * 0.3, want.reshape(ref.shape), rtol=1e-6)
        env.step(ref)
        # the reference driven through the learner's units is the reference (float32 rounding only)
        np.testing.assert_allclose(env.step_infos["applied_action"], want, rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("value,match", [("big", "action_scale must be one of"), (-1.0, "action_scale must be"),
                                         (True, "action_scale"), (float("nan"), "action_scale")])
def test_a_bad_action_scale_is_refused_with_its_name(value, match):
    with pytest.raises(fe.FormationEnvError, match=match):
        TrainConfig(scenario=SID, action_scale=value)


def test_a_residual_keeps_its_own_unit():
    with pytest.raises(fe.InvalidArgumentError, match="residual_scale"):
        TrainConfig(scenario=SID, mode="residual", action_scale=0.5)
    with pytest.raises(fe.InvalidArgumentError, match="residual_scale"):
        FormationSB3VecEnv(SID, 2, mode="residual", action_scale=0.5)


def test_a_trained_model_acts_in_the_units_it_was_trained_in(tmp_path):
    from train.policies import TrainedPolicy

    cfg = TrainConfig(scenario=SID, mode="joint", action_scale=0.5, num_envs=2, total_steps=128, eval_every=128,
                      checkpoint_every=128, eval_seeds=[10_000], algo_kwargs={"n_steps": 64, "batch_size": 64},
                      normalize=False)
    train(cfg, tmp_path / "run", progress=False)
    assert json.loads((tmp_path / "run" / "meta.json").read_text())["action_scale"] == 0.5
    policy = TrainedPolicy(fe.get_scenario(SID), tmp_path / "run" / "model.zip")
    venv = FormationSB3VecEnv(SID, 1, mode="joint", seed=4, action_scale=0.5)
    obs = venv.reset()
    act, _ = policy.model.predict(obs, deterministic=True)
    u = policy.act(venv.states()).u
    np.testing.assert_allclose(u.reshape(act.shape), 0.5 * act.astype(np.float64), rtol=1e-6)


def test_the_default_unit_is_the_references_and_goes_to_meta(tmp_path):
    cfg = TrainConfig(scenario=SID, mode="shared", num_envs=2, total_steps=64, eval_every=64, checkpoint_every=64,
                      eval_seeds=[10_000], algo_kwargs={"n_steps": 32, "batch_size": 64}, seed=7)
    train(cfg, tmp_path / "run", progress=False)
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert meta["action_scale"] == action_units.reference_scale(SID, 7)


def test_behaviour_cloning_of_sac_fits_the_reference_in_a_scaled_box():
    from stable_baselines3 import SAC

    from train.bc import clone, collect

    env = FormationSB3VecEnv(SID, 2, mode="joint", action_scale=0.5, reference_info=True)
    obs, act = collect(env, 600, progress=False)
    assert np.abs(act).max() > 1.0                       # the targets use the box beyond [-1, 1]
    model = SAC("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [64, 64]})
    before = np.mean((model.predict(obs, deterministic=True)[0] - act) ** 2)
    clone(model, obs, act, epochs=30, progress=False)
    after = np.mean((model.predict(obs, deterministic=True)[0] - act) ** 2)
    assert after < 0.2 * before


def _free_env(n, **kw):
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    base = FormationSB3VecEnv("Formation-Free-v0", n, mode="shared", action_scale=0.12, reference_info=True, seed=0,
                              collision_penalty=0.0, **kw)
    return VecNormalize(VecMonitor(base)), base


def test_demonstrations_are_normalised_with_the_frozen_statistics_and_carry_whole_returns():
    from train.bc import demonstrate

    env, _ = _free_env(2)
    demos = demonstrate(env, 2 * 450, gamma=0.9)
    # the same reference episodes in a twin env without normalisation: the raw observations and rewards
    twin = FormationSB3VecEnv("Formation-Free-v0", 2, mode="shared", action_scale=0.12, reference_info=True,
                              seed=0, collision_penalty=0.0)
    twin.reset()
    raw, rew, done = [], [], []
    for _ in range(45):
        obs = twin.local_observations().reshape(twin.num_envs, -1)
        raw.append(obs)
        _, r, d, _ = twin.step(twin.reference_actions())
        rew.append(r)
        done.append(d)
    raw = np.concatenate(raw)
    np.testing.assert_allclose(demos.obs[:len(raw)], env.normalize_obs(raw), rtol=1e-5, atol=1e-5)
    first = (raw[:twin.num_envs] - env.obs_rms.mean) / np.sqrt(env.obs_rms.var + env.epsilon)
    np.testing.assert_allclose(demos.obs[:twin.num_envs], np.clip(first, -10, 10), rtol=1e-5, atol=1e-5)
    # a whole return-to-go, summed forward from the raw rewards, scaled as VecNormalize scales them
    rew, done = np.array(rew), np.array(done)
    scale = 1.0 / np.sqrt(env.ret_rms.var + env.epsilon)
    assert not done.any() and demos.complete[0]          # no episode ends: whole because 0.9**45 < 0.01
    want = sum(0.9 ** t * rew[t, 0] * scale for t in range(len(rew)))
    assert demos.returns[0] == pytest.approx(want, rel=1e-4)
    assert not demos.complete[-1]                          # the last step's return is cut by the collection


def test_the_critic_warms_to_the_references_returns_and_cloning_reaches_the_reference():
    from stable_baselines3 import PPO

    from train.bc import clone, demonstrate, warm_critic
    from train.held_out import reference_score, team_episodes

    env, _ = _free_env(4)
    demos = demonstrate(env, 4 * 10 * 500, gamma=0.99)
    model = PPO("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [64, 64], "log_std_init": -3.5})
    clone(model, demos.obs, demos.actions, epochs=15, batch_size=512)
    losses = warm_critic(model, demos, epochs=10, batch_size=512)
    assert losses[-1] < 0.2 * losses[0]
    held = FormationSB3VecEnv("Formation-Free-v0", 4, mode="shared", action_scale=0.12, collision_penalty=0.0,
                              reset_seeds=[10_000, 10_001, 10_002, 10_003])
    cloned = team_episodes(held, lambda o: model.predict(env.normalize_obs(o), deterministic=True)[0])
    ref = reference_score(held)
    assert cloned["game_cost"] < 1.2 * ref["game_cost"]    # the observation and the unit suffice for Nash


def test_dagger_queries_the_reference_on_the_learners_own_states():
    from train.bc import learner_states

    class Still:                                   # a learner that never accelerates
        def predict(self, obs, deterministic=True):
            return np.zeros((len(obs), 2), np.float32), None

    env = FormationSB3VecEnv(SID, 1, mode="shared", seed=2, action_scale=0.5, reference_info=True)
    xs, ys = learner_states(env, Still(), 10 * 30)
    # second route: the same episode coasting, the reference asked on each state it passes
    twin = FormationSB3VecEnv(SID, 1, mode="shared", seed=2, action_scale=0.5, reference_info=False)
    twin.reset()
    ref = fe.make_policy("nash-nsb-all", SID)
    want_x, want_y = [], []
    for _ in range(30):
        want_x.append(twin.local_observations().reshape(10, -1))
        want_y.append(ref(twin.states())[0] / 0.5)
        twin.step(np.zeros((10, 2), np.float32))
    np.testing.assert_array_equal(xs, np.concatenate(want_x))              # the learner's states, not the reference's
    np.testing.assert_allclose(ys, np.concatenate(want_y), rtol=1e-6, atol=1e-7)
    assert np.abs(ys).max() > 0                     # the reference does want to act there


def test_a_dagger_run_records_its_rounds(tmp_path):
    cfg = TrainConfig(scenario="Formation-Free-v0", mode="shared", num_envs=2, total_steps=64, eval_every=64,
                      checkpoint_every=64, eval_seeds=[10_000], bc_samples=400, bc_epochs=2, dagger_rounds=2,
                      collision_penalty=0.0, algo_kwargs={"n_steps": 32, "batch_size": 64})
    train(cfg, tmp_path / "run", progress=False)
    rounds = json.loads((tmp_path / "run" / "bc.json").read_text())["dagger"]
    assert [r["round"] for r in rounds] == [1, 2] and [r["samples"] for r in rounds] == [800, 1200]
    with pytest.raises(fe.InvalidArgumentError, match="dagger_rounds needs bc_samples"):
        TrainConfig(scenario=SID, mode="shared", dagger_rounds=1)

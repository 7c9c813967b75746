"""MAPPO (train/mappo.py): the actor reads its own observation only, the critic the global state."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch as th  # noqa: E402

import formation_env as fe  # noqa: E402
from train.adapters import FormationSB3VecEnv  # noqa: E402
from train.mappo import CentralCriticPolicy  # noqa: E402
from train.run import TrainConfig, train  # noqa: E402

SID = "Formation-MovingObstacle-v0"


def _env(**kw):
    return FormationSB3VecEnv(SID, 2, mode="shared", seed=3, critic_state=True, **kw)


def test_each_vehicle_observes_its_own_view_then_the_state_and_its_index():
    env, plain = _env(), FormationSB3VecEnv(SID, 2, mode="shared", seed=3)
    obs, local = env.reset(), plain.reset()
    d, N = env.local_dim, env.N
    np.testing.assert_array_equal(obs[:, :d], local)                       # the actor's part: IPPO's observation
    # every vehicle sees its copy's state in the team's frame: by hand from the unpacked state
    s = env._ep.core.layout.unpack(env.states())
    lead = env.scenario.formation.leader
    k = s["obs_present"][..., None]
    team = np.concatenate([s["e"].reshape(2, -1), ((s["obs_p"] - s["p_d"][:, lead, None]) * k).reshape(2, -1),
                           ((s["obs_v"] - s["v_d"][:, lead, None]) * k).reshape(2, -1),
                           s["obs_r"] * s["obs_present"], s["obs_present"], s["a_ref"]], axis=1)
    np.testing.assert_allclose(obs[:, d:-N], np.repeat(team, N, axis=0).astype(np.float32))
    np.testing.assert_array_equal(obs[:, -N:], np.tile(np.eye(N, dtype=np.float32), (2, 1)))
    with pytest.raises(fe.InvalidArgumentError, match="needs mode 'shared'"):
        FormationSB3VecEnv(SID, 2, mode="joint", critic_state=True)


def test_the_actor_ignores_the_critics_part_and_the_critic_reads_it():
    from stable_baselines3 import PPO

    env = _env()
    model = PPO(CentralCriticPolicy, env, seed=0, device="cpu",
                policy_kwargs={"local_dim": env.local_dim, "net_arch": [32, 32]})
    obs = th.as_tensor(env.reset())
    changed = obs.clone()
    changed[:, env.local_dim:] += th.randn_like(changed[:, env.local_dim:])
    pol = model.policy
    with th.no_grad():
        a, a2 = pol.get_distribution(obs).distribution.mean, pol.get_distribution(changed).distribution.mean
        v, v2 = pol.predict_values(obs), pol.predict_values(changed)
    assert th.equal(a, a2)                                    # the actor: its own observation only
    assert not th.allclose(v, v2)                             # the critic: the global state
    local = obs.clone()
    local[:, :env.local_dim] += 1.0
    with th.no_grad():
        assert th.equal(pol.predict_values(local), v)         # ... and not the local part
    assert pol.vf_features_extractor.start == env.local_dim == pol.pi_features_extractor.stop


def test_a_mappo_run_trains_saves_and_is_evaluated(tmp_path):
    from train.policies import TrainedPolicy

    cfg = TrainConfig(scenario=SID, mode="shared", critic="state", num_envs=2, total_steps=256, eval_every=128,
                      checkpoint_every=128, eval_seeds=[10_000], action_scale=0.5,
                      algo_kwargs={"n_steps": 8, "batch_size": 32, "policy_kwargs": {"net_arch": [16, 16]}})
    model = train(cfg, tmp_path / "run", progress=False)
    assert isinstance(model.policy, CentralCriticPolicy)
    assert json.loads((tmp_path / "run" / "meta.json").read_text())["critic"] == "state"
    policy = TrainedPolicy(fe.get_scenario(SID), tmp_path / "run" / "model.zip")
    assert isinstance(policy.model.policy, CentralCriticPolicy)              # loads with its slices
    assert fe.simulate(SID, policy, seed=0).u.shape[1:] == (10, 2)
    # resumed from its checkpoint, the same class
    resumed = train(TrainConfig(**{**cfg.__dict__, "total_steps": 384}), tmp_path / "run", resume=True, progress=False)
    assert isinstance(resumed.policy, CentralCriticPolicy)


def test_the_state_critic_is_refused_outside_shared_ppo():
    with pytest.raises(fe.InvalidArgumentError, match="MAPPO"):
        TrainConfig(scenario=SID, mode="joint", critic="state")
    with pytest.raises(fe.InvalidArgumentError, match="critic must be one of"):
        TrainConfig(scenario=SID, mode="shared", critic="global")

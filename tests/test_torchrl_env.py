"""train.torchrl_env: the batched core as one TorchRL env, against the core stepped directly."""

import numpy as np
import pytest

pytest.importorskip("torchrl")

import torch  # noqa: E402

import formation_env as fe  # noqa: E402
from formation_env.envs.episode import Episodes  # noqa: E402
from formation_env.envs.options import EnvOptions  # noqa: E402
from train.features import critic_features  # noqa: E402
from train.torchrl_env import GROUP, FormationTorchRLEnv  # noqa: E402

SID = "Formation-MovingObstacle-v0"


def test_torchrls_check_env_specs_passes_and_the_group_holds_every_vehicle():
    from torchrl.envs.utils import check_env_specs

    env = FormationTorchRLEnv(SID, 3, action_scale=0.5, collision_penalty=10.0)
    check_env_specs(env)
    n = fe.get_scenario(SID).formation.n_vehicles
    assert env.group_map == {GROUP: [f"vehicle_{i}" for i in range(n)]}


def test_steps_equal_the_core_stepped_directly_in_the_action_units():
    B, scale, seed = 4, 0.4, 11
    env = FormationTorchRLEnv(SID, B, action_scale=scale, collision_penalty=7.0)
    env.set_seed(seed)
    td = env.reset()
    ep = Episodes(SID, B, EnvOptions(reference_info=False, collision_penalty=7.0))
    ep.reset(seeds=[seed + i for i in range(B)])
    rng = np.random.default_rng(0)
    n = ep.core.N
    for _ in range(60):
        np.testing.assert_array_equal(td[GROUP, "observation"].numpy(), ep.local_observations())
        want_state = critic_features(ep.state(), ep.core.layout, ep.scenario.formation.leader)[::n, :-n]
        np.testing.assert_array_equal(td["state"].numpy(), want_state)
        a = rng.uniform(-2, 2, (B, n, 2)).astype(np.float32)
        td[GROUP, "action"] = torch.from_numpy(a)
        td = env.step(td)
        reward, terminated, truncated = ep.step(scale * a.astype(np.float64))
        np.testing.assert_array_equal(td["next", GROUP, "reward"].numpy()[..., 0], reward.astype(np.float32))
        assert not td["next", "done"].any()
        td = td["next"]


def test_a_copy_ends_for_the_whole_team_at_the_scenarios_length_and_reset_flags_restart_only_it():
    sc = fe.get_scenario(SID)
    env = FormationTorchRLEnv(SID, 2)
    env.set_seed(0)
    roll = env.rollout(sc.n_steps, break_when_any_done=False)
    last = roll[:, -1]["next"]
    assert last["done"].all() and last["truncated"].all() and not last["terminated"].any()
    assert last[GROUP, "done"].shape == (2, sc.formation.n_vehicles, 1) and last[GROUP, "done"].all()
    assert not roll[:, :-1]["next", "done"].any()
    # as a collector does: the last step's entries, and the flags of the copies to restart
    td = env.reset(last.clone().set("_reset", torch.tensor([[False], [True]])))
    assert env._ep.core.steps.tolist() == [sc.n_steps, 0]
    assert torch.equal(td[GROUP, "observation"][0], last[GROUP, "observation"][0])     # copy 0 untouched
    td = env.reset(td.clone().set((GROUP, "_reset"), torch.ones(2, sc.formation.n_vehicles, 1, dtype=torch.bool)))
    assert env._ep.core.steps.tolist() == [0, 0]


def test_a_seed_repeats_the_episodes_and_another_seed_does_not():
    def first(seed):
        env = FormationTorchRLEnv("Formation-RandomObstacles-v0", 2)
        env.set_seed(seed)
        return env.reset()["state"]

    assert torch.equal(first(3), first(3)) and not torch.equal(first(3), first(4))


def test_bad_arguments_and_actions_beyond_the_box_are_refused():
    with pytest.raises(fe.FormationEnvError, match="num_envs"):
        FormationTorchRLEnv(SID, 0)
    with pytest.raises(fe.FormationEnvError, match="action_scale"):
        FormationTorchRLEnv(SID, 1, action_scale=0.0)
    with pytest.raises(fe.FormationEnvError, match="unknown_option"):
        FormationTorchRLEnv(SID, 1, unknown_option=1)
    env = FormationTorchRLEnv(SID, 1, action_scale=0.5)
    td = env.reset()
    td[GROUP, "action"] = torch.full((1, fe.get_scenario(SID).formation.n_vehicles, 2), 21.0)   # 10.5 m/s^2
    with pytest.raises(fe.InvalidArgumentError, match="outside the bound"):
        env.step(td)

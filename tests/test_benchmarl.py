"""BenchMARL on every scenario: the task's env passes TorchRL's checks, its state is the team's
frame, its actions are in the reference's units, and MAPPO and IPPO run from the command line."""

import json

import numpy as np
import pytest

pytest.importorskip("benchmarl")

import formation_env as fe  # noqa: E402
from train.benchmarl_run import algorithm_config, experiment_config  # noqa: E402
from train.benchmarl_run import main as benchmarl_main  # noqa: E402
from train.benchmarl_task import GROUP, FormationTask, formation_task  # noqa: E402
from train.features import critic_features  # noqa: E402

SID = "Formation-MovingObstacle-v0"
# TorchRL names the PettingZoo version it was tested with (1.24.3); this package needs 1.24 or later
pytestmark = pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested")


def _env(sid, scale=0.5, penalty=10.0, transforms=False):
    task = FormationTask(name=sid, config={"scenario": sid, "action_scale": scale, "collision_penalty": penalty})
    env = task.get_env_fun(1, True, 0, "cpu")()
    if transforms:
        from torchrl.envs import TransformedEnv

        env = TransformedEnv(env)
        for t in task.get_env_transforms(env.base_env):
            env.append_transform(t)
    return task, env


@pytest.mark.parametrize("sid", fe.list_scenarios())
def test_every_scenarios_task_env_passes_torchrls_check_env_specs(sid):
    from torchrl.envs.utils import check_env_specs

    task, env = _env(sid, transforms=True)
    check_env_specs(env)
    assert task.max_steps(env) == fe.get_scenario(sid).n_steps


def test_one_group_of_every_vehicle_and_the_state_in_the_teams_frame():
    task, env = _env(SID)
    n = fe.get_scenario(SID).formation.n_vehicles
    assert task.group_map(env) == {GROUP: [f"vehicle_{i}" for i in range(n)]}
    assert "state" not in task.observation_spec(env).keys()
    td = env.reset()
    raw = env._env.unwrapped.state()                                      # the PettingZoo env's global state
    pz = env._env.unwrapped
    want = critic_features(raw[None], pz._ep.core.layout, pz.scenario.formation.leader)[0, :-n]
    np.testing.assert_allclose(td["state"].numpy(), want, rtol=0, atol=0)
    assert td["state"].shape[-1] == task.state_spec(env)["state"].shape[-1] == want.size


def test_actions_are_the_reference_units_clipped_to_the_box():
    scale = 0.25
    _, env = _env(SID, scale=scale, transforms=True)
    plain = fe.parallel_env(SID, reference_info=False, collision_penalty=10.0)
    td = env.reset()
    plain.reset(seed=0)
    n = len(plain.possible_agents)
    import torch

    act = torch.full((n, 2), 1.5)                                         # 1.5 units: 0.375 m/s^2
    act[0] = 1e6                                                          # far beyond the box: clipped to u_max
    td[GROUP, "action"] = act
    out = env.step(td)
    u = {a: np.full(2, 1.5 * scale) for a in plain.possible_agents}
    u["vehicle_0"] = np.full(2, plain.unwrapped.scenario.u_max)
    obs, rew, *_ = plain.step(u)
    np.testing.assert_allclose(out["next", GROUP, "observation"].numpy(),
                               np.stack([obs[a] for a in plain.possible_agents]), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out["next", GROUP, "reward"].numpy().ravel(),
                               np.array([rew[a] for a in plain.possible_agents]), rtol=1e-6)


def test_ppo_explores_unsquashed_in_the_action_units():
    assert algorithm_config("mappo").use_tanh_normal is False
    assert algorithm_config("ippo").use_tanh_normal is False


def test_the_task_prices_contacts_and_refuses_a_penalty_under_which_a_floor_wins():
    task = formation_task(SID)
    s = task.settings
    assert s.check.passed and s.collision_penalty > 0 and task.config["collision_penalty"] == s.collision_penalty
    assert 0 < s.action_scale < fe.get_scenario(SID).u_max
    with pytest.raises(fe.InvalidArgumentError, match="a floor beats the reference"):
        formation_task(SID, collision_penalty=0.0)        # contacts free: coasting through the obstacle wins


def test_mappos_critic_reads_the_state_and_ippos_does_not(tmp_path):
    from benchmarl.experiment import Experiment
    from benchmarl.models.mlp import MlpConfig

    task = formation_task(SID)
    keys = {}
    for name in ("mappo", "ippo"):
        (tmp_path / name).mkdir()
        exp = Experiment(task=task, algorithm_config=algorithm_config(name), model_config=MlpConfig.get_from_yaml(),
                         critic_model_config=MlpConfig.get_from_yaml(), seed=0,
                         config=experiment_config(400, 200, 1, 0, tmp_path / name))
        critic = exp.algorithm.get_critic(GROUP)
        policy = exp.algorithm.get_policy_for_collection()
        keys[name] = (set(map(str, critic.in_keys)), set(map(str, policy.in_keys)))
    assert "state" in keys["mappo"][0] and not any("state" in k for k in keys["mappo"][1])
    assert not any("state" in k for k in keys["ippo"][0])


def test_mappo_and_ippo_run_from_one_command(tmp_path):
    rc = benchmarl_main(["--algorithms", "mappo", "ippo", "--scenarios", SID, "--frames", "400",
                         "--frames-per-batch", "200", "--envs", "1", "--evaluation-interval", "0",
                         "--out", str(tmp_path)])
    assert rc == 0
    for name in ("mappo", "ippo"):
        folder = tmp_path / f"{name}-{SID}-seed0"
        assert json.loads((folder / "objective.json").read_text())["passed"]
        frames = list(folder.glob("*/*/scalars/counters_total_frames.csv"))
        assert len(frames) == 1
        assert float(frames[0].read_text().strip().splitlines()[-1].split(",")[-1]) == 400


@pytest.mark.parametrize("argv, message", [
    (["--algorithms", "qmix", "--scenarios", SID], "continuous-action algorithms"),
    (["--algorithms", "mappo", "--scenarios", "Formation-Nowhere-v0"], "Formation-Nowhere-v0"),
    (["--algorithms", "mappo", "--scenarios", SID, "--frames", "0"], "frames"),
])
def test_the_command_refuses_what_it_cannot_run(argv, message, capsys, tmp_path):
    assert benchmarl_main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err

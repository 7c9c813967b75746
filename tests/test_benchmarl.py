"""BenchMARL on every scenario: the task's env passes TorchRL's checks, clips to its box, prices
contacts, and MAPPO and IPPO run from the command line (the env itself: test_torchrl_env.py)."""

import json

import pytest

pytest.importorskip("benchmarl")

import formation_env as fe  # noqa: E402
from train.benchmarl_run import algorithm_config, experiment_config  # noqa: E402
from train.benchmarl_run import main as benchmarl_main  # noqa: E402
from train.benchmarl_task import GROUP, FormationTask, formation_task  # noqa: E402

SID = "Formation-MovingObstacle-v0"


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


def test_one_group_of_every_vehicle_and_the_state_apart_from_the_observations():
    task, env = _env(SID)
    n = fe.get_scenario(SID).formation.n_vehicles
    assert task.group_map(env) == {GROUP: [f"vehicle_{i}" for i in range(n)]}
    assert "state" not in task.observation_spec(env).keys()
    assert set(task.observation_spec(env)[GROUP].keys()) == {"observation"}
    assert task.state_spec(env)["state"].shape == env.observation_spec["state"].shape[1:]     # one copy's


def test_the_task_clips_actions_to_the_box():
    import torch

    scale = 0.25
    _, env = _env(SID, scale=scale, transforms=True)
    _, plain = _env(SID, scale=scale)
    td, ref = env.reset(), plain.reset()
    act = torch.full(ref[GROUP, "observation"].shape[:-1] + (2,), 1.5)
    act[:, 0] = 1e6                                        # far beyond the box: clipped to its edge, u_max
    td[GROUP, "action"] = act
    ref[GROUP, "action"] = act.clamp(max=fe.get_scenario(SID).u_max / scale)
    out, want = env.step(td), plain.step(ref)
    assert torch.equal(out["next", GROUP, "observation"], want["next", GROUP, "observation"])
    assert torch.equal(out["next", GROUP, "reward"], want["next", GROUP, "reward"])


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

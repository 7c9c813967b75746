"""Training with stable-baselines3 (the train extra): every mode runs, saves, loads, resumes, repeats."""

import dataclasses
import json
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch as th  # noqa: E402

import formation_env as fe  # noqa: E402
from formation_env.suite.evaluate import evaluate  # noqa: E402
from train.adapters import FormationSB3VecEnv  # noqa: E402
from train.bc import clone, collect  # noqa: E402
from train.policies import trained_policy_factory  # noqa: E402
from train.run import TrainConfig, checkpoints, main, train  # noqa: E402

SMALL = {"n_steps": 64, "batch_size": 256, "n_epochs": 2, "policy_kwargs": {"net_arch": [32, 32]}}


def _cfg(**kw):
    base = dict(num_envs=4, total_steps=2048, eval_every=1024, checkpoint_every=1024, eval_seeds=[10_000, 10_001],
                algo_kwargs=SMALL, scenario="Formation-MovingObstacle-v0")
    base.update(kw)
    return TrainConfig(**base)


@pytest.mark.parametrize("algo,mode,bc", [("ppo", "joint", 0), ("sac", "joint", 0), ("ppo", "shared", 0),
                                          ("ppo", "residual", 0), ("ppo", "shared", 512)])
def test_every_training_mode_runs_and_its_model_goes_through_the_suite(tmp_path, algo, mode, bc):
    kw = SMALL if algo == "ppo" else {"learning_starts": 256, "batch_size": 64, "buffer_size": 4096,
                                      "policy_kwargs": {"net_arch": [32, 32]}}  # SB3 saves the whole buffer
    cfg = _cfg(algo=algo, mode=mode, bc_samples=bc, bc_epochs=2, algo_kwargs=kw,
               total_steps=2048)
    run = tmp_path / "run"
    model = train(cfg, run, progress=False)
    assert model.num_timesteps >= cfg.total_steps
    for name in ("model.zip", "meta.json", "vecnormalize.pkl", "eval.csv", "reference.json", "config.json"):
        assert (run / name).exists(), name
    assert list((run / "tb").iterdir())                                   # TensorBoard logs
    if bc:
        record = json.loads((run / "bc.json").read_text())
        assert record["epoch_losses"][-1] < record["epoch_losses"][0]
        assert record["critic_samples"] == 0 and "critic_losses" not in record   # 512 samples: no whole return
    factory, desc = trained_policy_factory(run / "model.zip")
    assert mode in desc
    rows = evaluate({"trained": factory}, ["Formation-MovingObstacle-v0"], [10_000], tmp_path / "suite",
                    figures=False, progress=False)
    assert len(rows) == 1 and len(rows[0]["player_costs"]) == 10 and np.isfinite(rows[0]["cost_total"])


def test_resume_continues_from_the_last_checkpoint_with_the_step_counter_intact(tmp_path):
    run = tmp_path / "run"
    train(_cfg(total_steps=2048), run, progress=False)
    ck = run / "checkpoints"
    assert [p.name for _, p in checkpoints(ck)] == ["step_1024", "step_2048"]
    shutil.rmtree(ck / "step_2048")                         # as if killed between 1024 and 2048
    (run / "model.zip").unlink()
    with pytest.raises(FileExistsError):
        train(_cfg(total_steps=3072), run, progress=False)    # a second start without --resume is refused
    model = train(_cfg(total_steps=3072), run, resume=True, progress=False)
    assert model.num_timesteps == 3072
    assert [n for n, _ in checkpoints(ck)] == [2048, 3072]  # counted on from 1024, not from 0 (two kept)
    evals = [int(line.split(",")[0]) for line in (run / "eval.csv").read_text().splitlines()[1:]]
    assert evals == sorted(set(evals)) and evals[-1] >= 2048  # the rows after 1024 made once, not twice


def test_a_resumed_ppo_run_makes_every_update_and_a_damaged_checkpoint_is_skipped(tmp_path, capsys):
    full = train(_cfg(total_steps=2048), tmp_path / "full", progress=False)
    run = tmp_path / "run"
    train(_cfg(total_steps=2048), run, progress=False)
    ck = run / "checkpoints"
    (ck / "step_2048" / "model.zip").write_bytes(b"torn")    # the newest checkpoint damaged
    (run / "meta.json").unlink()
    model = train(_cfg(total_steps=2048), run, resume=True, progress=False)
    assert "skipped a damaged checkpoint (step_2048" in capsys.readouterr().err
    assert model.num_timesteps == 2048 and model._n_updates == full._n_updates   # no update lost


@pytest.mark.parametrize("algo,mode", [("ppo", "joint"), ("sac", "joint"), ("ppo", "shared"), ("ppo", "residual")])
def test_a_resumed_run_equals_the_uninterrupted_one_bit_for_bit(tmp_path, algo, mode):
    kw = dict(algo=algo, mode=mode, num_envs=2, checkpoint_every=512, scenario="Formation-StaticObstacle-v0",
              algo_kwargs={"n_steps": 128, "batch_size": 128} if algo == "ppo" else {"learning_starts": 200,
                                                                                    "batch_size": 64,
                                                                                    "buffer_size": 4096})
    total = 2048 if algo == "ppo" else 1024
    whole = train(_cfg(total_steps=total, **kw), tmp_path / "whole", progress=False)
    train(_cfg(total_steps=total // 2, **kw), tmp_path / "split", progress=False)      # stopped half-way
    split = train(_cfg(total_steps=total, **kw), tmp_path / "split", resume=True, progress=False)
    a, b = whole.policy.state_dict(), split.policy.state_dict()
    assert all(th.equal(a[k], b[k]) for k in a)           # the same updates on the same data
    rows = [_eval_rows(tmp_path / name / "eval.csv") for name in ("whole", "split")]
    assert [r[:-1] for r in rows[0]] == [r[:-1] for r in rows[1]]      # every score; the wall time differs
    clock = [float(r[-1]) for r in rows[1][1:]]
    assert rows[1][0][-1] == "wall_seconds" and clock == sorted(clock) and clock[0] >= 0   # resumed, still on


def _eval_rows(path):
    return [line.split(",") for line in path.read_text().splitlines()]


@pytest.mark.parametrize("learning_rate", [3e-4, "lin_0.001"])
def test_ppo_interrupted_mid_rollout_resumes_bit_for_bit(tmp_path, monkeypatch, learning_rate):
    from stable_baselines3.common.callbacks import BaseCallback

    import train.run as run_module

    kw = dict(num_envs=2, checkpoint_every=512, scenario="Formation-StaticObstacle-v0",
              algo_kwargs={"n_steps": 128, "batch_size": 128, "learning_rate": learning_rate})
    whole = train(_cfg(total_steps=2048, **kw), tmp_path / "whole", progress=False)

    class CtrlC(BaseCallback):  # Ctrl-C 76 steps into the rollout that starts at 1024
        def _on_step(self):
            if self.num_timesteps == 1100:
                raise KeyboardInterrupt
            return True

    real = run_module.CallbackList
    monkeypatch.setattr(run_module, "CallbackList", lambda cbs: real([*cbs, CtrlC()]))
    with pytest.raises(KeyboardInterrupt):
        train(_cfg(total_steps=2048, **kw), tmp_path / "split", progress=False)
    monkeypatch.undo()
    split = train(_cfg(total_steps=2048, **kw), tmp_path / "split", resume=True, progress=False)
    a, b = whole.policy.state_dict(), split.policy.state_dict()
    assert all(th.equal(a[k], b[k]) for k in a)
    if isinstance(learning_rate, str):      # the resumed run kept the line: 1e-3 at the start, 0 at the end
        assert split.lr_schedule(1.0) == pytest.approx(1e-3) and split.lr_schedule(0.25) == pytest.approx(2.5e-4)
        assert split.policy.optimizer.param_groups[0]["lr"] == 0.0       # the last update's progress: 0 left


def test_a_linear_schedule_reaches_the_optimiser_and_a_wrong_one_is_refused(tmp_path):
    from train import schedules

    resolved = schedules.resolve({"learning_rate": "lin_0.002", "clip_range": "lin_0.2", "n_steps": 8})
    assert resolved["n_steps"] == 8
    lr = resolved["learning_rate"]
    assert lr(1.0) == pytest.approx(0.002) and lr(0.5) == pytest.approx(1e-3)
    assert resolved["clip_range"](0.0) == 0.0
    cfg = _cfg(total_steps=1024, algo_kwargs={**SMALL, "learning_rate": "lin_0.001"})
    model = train(cfg, tmp_path / "run", progress=False)
    assert model.policy.optimizer.param_groups[0]["lr"] == 0.0       # decayed to 0 by the last update
    assert json.loads((tmp_path / "run" / "config.json").read_text())["algo_kwargs"]["learning_rate"] == "lin_0.001"
    for bad in ("cos_0.1", "lin_", "lin_-1", "lin_nan", "lin_inf"):
        with pytest.raises(fe.InvalidArgumentError, match=r"'lin_<start>'"):
            _cfg(algo_kwargs={"clip_range": bad})


def test_a_checkpoint_without_run_state_still_resumes_and_says_so(tmp_path, capsys):
    run = tmp_path / "run"
    train(_cfg(total_steps=1024), run, progress=False)
    for _, ck in checkpoints(run / "checkpoints"):
        (ck / "run_state.pkl").unlink()                    # as an older release wrote them
    assert train(_cfg(total_steps=2048), run, resume=True, progress=False).num_timesteps == 2048
    assert "holds no run state" in capsys.readouterr().err


def test_resume_refuses_another_config_and_leaves_a_finished_run_alone(tmp_path):
    run = tmp_path / "run"
    train(_cfg(total_steps=1024), run, progress=False)
    stamp = (run / "model.zip").stat().st_mtime_ns
    train(_cfg(total_steps=1024), run, resume=True, progress=False)
    assert (run / "model.zip").stat().st_mtime_ns == stamp
    with pytest.raises(ValueError, match=r"\['scenario'\] differ"):
        train(_cfg(total_steps=1024, scenario="Formation-Free-v0"), run, resume=True, progress=False)
    assert json.loads((run / "config.json").read_text())["scenario"] == "Formation-MovingObstacle-v0"


def test_sac_checkpoints_keep_the_replay_buffer(tmp_path):
    kw = {"learning_starts": 64, "batch_size": 32, "buffer_size": 4096, "policy_kwargs": {"net_arch": [16]}}
    run = tmp_path / "run"
    train(_cfg(algo="sac", algo_kwargs=kw, total_steps=1024, num_envs=2, eval_every=1024,
               checkpoint_every=512), run, progress=False)
    for _, path in checkpoints(run / "checkpoints"):
        assert (path / "replay_buffer.pkl").stat().st_size > 1000
    (run / "checkpoints" / "step_1024" / "replay_buffer.pkl").unlink()
    (run / "meta.json").unlink()
    model = train(_cfg(algo="sac", algo_kwargs=kw, total_steps=1024, num_envs=2, eval_every=1024,
                       checkpoint_every=512), run, resume=True, progress=False)
    assert model.replay_buffer.size() > 0                   # from step_512, the one whole with its buffer


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_a_killed_or_interrupted_run_resumes(tmp_path, sig):
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({**dataclasses.asdict(_cfg(total_steps=8192, eval_every=2048,
                                                          checkpoint_every=1024))}))
    run = tmp_path / "run"
    # Ctrl-C's default in the child: a shell's background job (`pytest ... &`) ignores SIGINT, and a
    # child inherits that unless the parent process happens to have installed a handler of its own
    proc = subprocess.Popen([sys.executable, "-m", "train.run", "--config", str(cfg), "--out", str(run),
                             "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not checkpoints(run / "checkpoints"):
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert not (run / "meta.json").exists(), "the signal came after the run had finished"
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "checkpoint saved" in err and "Traceback" not in err
    assert main(["--config", str(cfg), "--out", str(run), "--resume", "--no-progress"]) == 0
    assert json.loads((run / "meta.json").read_text())["steps"] == 8192
    evals = [int(line.split(",")[0]) for line in (run / "eval.csv").read_text().splitlines()[1:]]
    assert evals == sorted(set(evals))


def test_train_config_files_are_checked(tmp_path, capsys):
    for text in ("", "[1, 2]", '{"normalise": true}'):
        (tmp_path / "c.json").write_text(text)
        assert main(["--config", str(tmp_path / "c.json"), "--out", str(tmp_path / "r")]) == 2
    assert main(["--config", str(tmp_path / "missing.json"), "--out", str(tmp_path / "r")]) == 2
    assert not (tmp_path / "r" / "config.json").exists()


def test_resume_without_a_checkpoint_is_an_error(tmp_path, capsys):
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"num_envs": 2, "total_steps": 128}))
    assert main(["--config", str(cfg), "--out", str(tmp_path / "none"), "--resume", "--no-progress"]) == 2
    assert "no checkpoint" in capsys.readouterr().err


def test_the_same_seed_gives_the_same_first_updates(tmp_path):
    def first_update(seed, name):
        model = train(_cfg(total_steps=256, seed=seed), tmp_path / name, progress=False)
        return [p.detach().clone() for p in model.policy.parameters()]

    a, b, c = first_update(1, "a"), first_update(1, "b"), first_update(2, "c")
    assert all(th.equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(th.equal(x, y) for x, y in zip(a, c, strict=True))


def test_config_errors_are_named(tmp_path):
    with pytest.raises(ValueError, match="algo"):
        TrainConfig(algo="dqn")
    with pytest.raises(ValueError, match="residual"):
        TrainConfig(mode="residual", bc_samples=10)
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"algo": "ppo", "num_env": 4}))
    with pytest.raises(ValueError, match="num_env"):
        TrainConfig.from_file(path)


def test_adapter_follows_the_vector_env_and_the_sb3_reset_convention():
    sc = "Formation-RandomObstacles-v0"
    B, T = 3, 12
    sb3 = FormationSB3VecEnv(sc, B, mode="joint", seed=5, max_episode_steps=T, observation="state")
    gym_vec = fe.FormationVectorEnv(B, scenario=sc, max_episode_steps=T)
    obs = sb3.reset()
    ref, _ = gym_vec.reset(seed=5)
    np.testing.assert_array_equal(obs, ref.astype(np.float32))
    rng = np.random.default_rng(0)
    for k in range(T):
        a = rng.uniform(-1, 1, (B, 20)).astype(np.float32)
        obs, rew, done, infos = sb3.step(a)
        ref, team, term, trunc, _ = gym_vec.step(a.reshape(B, 10, 2).astype(np.float64) * 10.0)
        np.testing.assert_allclose(rew, team, rtol=1e-6)
        if k < T - 1:
            np.testing.assert_array_equal(obs, ref.astype(np.float32))
            assert not done.any()
    assert done.all() and all(i["TimeLimit.truncated"] for i in infos)
    for b in range(B):                                      # the final state in the info, a fresh one returned
        np.testing.assert_array_equal(infos[b]["terminal_observation"], ref[b].astype(np.float32))
        assert obs[b, -1] == 0.0                              # time of the new episode's first state


def test_joint_local_observations_are_the_vehicles_side_by_side():
    env = FormationSB3VecEnv("Formation-MovingObstacle-v0", 2, mode="joint")
    obs = env.reset()
    np.testing.assert_array_equal(obs.reshape(2, 10, -1), env.local_observations())
    with pytest.raises(ValueError, match="observation"):
        FormationSB3VecEnv("Formation-MovingObstacle-v0", 2, mode="shared", observation="state")


def test_reference_avoid_names_the_reference_the_env_runs():
    tight = "Formation-StaticObstacleLeaderTight-v0"           # its scenario's reference avoids with the leader
    assert FormationSB3VecEnv(tight, 1, mode="residual").reference_avoid == "leader"
    assert FormationSB3VecEnv(tight, 1, mode="residual", reference_avoid="all").reference_avoid == "all"
    assert FormationSB3VecEnv(tight, 1, mode="joint", reference_info=False).reference_avoid is None


def test_shared_mode_gives_one_sample_per_vehicle():
    env = FormationSB3VecEnv("Formation-MovingObstacle-v0", 2, mode="shared", reference_info=True)
    obs = env.reset()
    assert obs.shape == (20, fe.ObservationLayout(fe.get_scenario("Formation-MovingObstacle-v0").formation).dim)
    _, rew, done, _ = env.step(np.zeros((20, 2), np.float32))
    inf = env.step_infos                                     # each vehicle is rewarded with its own reward
    contact = inf["obstacle_contact"] | inf["vehicle_contact"]
    own = -(inf["cost_formation"] + inf["cost_tracking"] + inf["cost_control"]) - 1.0 * contact
    np.testing.assert_allclose(rew, own.reshape(-1), rtol=1e-6)
    assert done.shape == (20,) and not done.any()


def test_behaviour_cloning_fits_the_reference():
    from stable_baselines3 import PPO

    env = FormationSB3VecEnv("Formation-MovingObstacle-v0", 4, mode="shared", reference_info=True)
    obs, act = collect(env, 2000, progress=False)
    model = PPO("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [64, 64]})
    before = np.mean((model.predict(obs, deterministic=True)[0] - act) ** 2)
    clone(model, obs, act, epochs=20, progress=False)
    after = np.mean((model.predict(obs, deterministic=True)[0] - act) ** 2)
    assert after < 0.2 * before


def test_learning_curves_are_drawn_from_the_eval_logs(tmp_path):
    from train.curves import main as curves

    train(_cfg(total_steps=2048), tmp_path / "a", progress=False)
    assert curves([str(tmp_path / "a"), "--out", str(tmp_path / "c.png")]) == 0
    assert (tmp_path / "c.png").stat().st_size > 10_000


def test_grouped_learning_curves_share_a_colour_and_a_legend_entry(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from train.curves import plot

    drawn, save = [], Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: (drawn.append(self), save(self, *a, **k))[1])

    def run(name):
        return {"name": name, "steps": np.arange(3.0), "game_cost": np.array([3.0, 2.0, 1.0]),
                "contact_share": np.zeros(3), "wall_seconds": np.arange(3.0),
                "reference": {"game_cost": 1.0, "contact_share": 0.0}}

    runs = [run("a_s0"), run("a_s1"), run("b_s0")]
    plot(runs, tmp_path / "g.png", group=lambda name: name.rsplit("_s", 1)[0])
    contact = drawn[-1].axes[2]
    assert [t.get_text() for t in contact.get_legend().get_texts()] == ["a", "b", "reference"]
    colours = [line.get_color() for line in contact.get_lines()[:3]]
    assert colours[0] == colours[1] != colours[2]
    plot(runs, tmp_path / "u.png")                      # ungrouped: a colour and an entry per run
    contact = drawn[-1].axes[2]
    assert [t.get_text() for t in contact.get_legend().get_texts()] == ["a_s0", "a_s1", "b_s0", "reference"]
    assert len({line.get_color() for line in contact.get_lines()[:3]}) == 3


def test_a_trained_model_is_named_on_the_command_line(tmp_path, capsys):
    from formation_env.cli import main as cli

    train(_cfg(total_steps=1024), tmp_path / "run", progress=False)
    assert cli(["evaluate", "--policies", f"mine=sb3:{tmp_path / 'run' / 'model.zip'}", "zero", "--scenarios",
                "Formation-MovingObstacle-v0", "--seeds", "1", "--out", str(tmp_path / "ev"), "--no-figures"]) == 0
    assert "| mine |" in capsys.readouterr().out


def test_log_cost_reward_keeps_the_order_of_the_step_costs():
    kw = dict(mode="joint", seed=3, max_episode_steps=50)
    plain = FormationSB3VecEnv("Formation-MovingObstacle-v0", 2, **kw)
    logged = FormationSB3VecEnv("Formation-MovingObstacle-v0", 2, reward="log_cost", **kw)
    plain.reset(), logged.reset()
    a = np.random.default_rng(0).uniform(-0.3, 0.3, (2, 20)).astype(np.float32)
    _, r_plain, _, _ = plain.step(a)
    _, r_log, _, _ = logged.step(a)
    per_vehicle = plain.step_rewards                        # the same true rewards in both
    np.testing.assert_array_equal(per_vehicle, logged.step_rewards)
    np.testing.assert_allclose(r_log, -np.log1p(-per_vehicle / 0.1).sum(axis=1), rtol=1e-6)
    np.testing.assert_allclose(r_plain, per_vehicle.sum(axis=1), rtol=1e-6)
    with pytest.raises(ValueError, match="reward"):
        FormationSB3VecEnv("Formation-MovingObstacle-v0", 2, reward="exp")


def test_a_residual_corrects_the_reference_it_was_trained_on(tmp_path):
    run = tmp_path / "run"
    train(_cfg(mode="residual", total_steps=256, eval_every=10_000), run, progress=False)
    meta = json.loads((run / "meta.json").read_text())
    assert meta["reference_avoid"] == "all" and meta["reference"] == "nash-nsb-all"
    tight = fe.get_scenario("Formation-StaticObstacleLeaderTight-v0")
    assert tight.reference_policy == "nash-nsb-leader-r"            # the scenario's own default differs
    from train.policies import TrainedPolicy
    policy = TrainedPolicy(tight, run / "model.zip")
    assert policy._reference.avoid == "all"
    env = fe.parallel_env(tight, reference_info=False)
    env.reset(seed=0)
    state = env.state()[None]
    nominal = policy.act(state).u_nominal                                  # the command the residual corrects
    np.testing.assert_array_equal(nominal, fe.NashNSBBCPolicy(tight, avoid="all")(state))


def test_shared_mode_matches_supersuit_over_the_pettingzoo_env():
    """Second route for parameter sharing: SuperSuit's vector env over the PettingZoo env."""
    ss = pytest.importorskip("supersuit")
    sc = "Formation-MovingObstacle-v0"
    theirs = ss.pettingzoo_env_to_vec_env_v1(fe.parallel_env(sc, reference_info=False))
    ours = FormationSB3VecEnv(sc, 1, mode="shared", seed=3, collision_penalty=1.0)
    obs, _ = theirs.reset(seed=3)
    np.testing.assert_array_equal(ours.reset(), obs)
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-1, 1, (10, 2)).astype(np.float32)
        obs, rew, _, _, _ = theirs.step(a * np.float32(10.0))          # SuperSuit passes actions in m/s^2
        o2, r2, _, _ = ours.step(a)
        # the same up to float32 rounding of the scaled actions
        np.testing.assert_allclose(o2, obs, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(r2, rew, rtol=1e-5)


def test_set_attr_sets_every_sub_env_or_refuses():
    env = FormationSB3VecEnv("Formation-MovingObstacle-v0", 2, mode="shared")
    env.set_attr("residual_scale_note", 1.0)
    env.set_attr("residual_scale_note", 2.0, indices=range(env.num_envs))
    assert env.get_attr("residual_scale_note", indices=[3]) == [2.0]
    with pytest.raises(fe.InvalidArgumentError, match="every sub-env at once"):
        env.set_attr("residual_scale_note", 3.0, indices=[0, 1])
    assert env.residual_scale_note == 2.0


def test_residual_mode_wraps_any_reference():
    pytest.importorskip("daqp")
    env = FormationSB3VecEnv("Formation-MovingObstacle-v0", 1, mode="residual", reference="nash-cbf")
    assert env.reference.name == "nash-cbf" and env.reference_avoid is None
    env.reset()
    state = env.states()
    env.step(np.zeros((1, 20), np.float32))                   # a zero residual applies the CBF command
    want = fe.make_policy("nash-cbf", env.scenario)(state)
    np.testing.assert_allclose(env.step_infos["applied_action"], want, atol=1e-9)


def test_a_run_with_nearest_vehicles_and_agent_id_is_evaluated_with_them(tmp_path):
    from train.policies import TrainedPolicy

    cfg = TrainConfig(scenario="Formation-MovingObstacle-v0", mode="shared", k_vehicles=2, agent_id=True,
                      num_envs=2, total_steps=128, eval_every=128, checkpoint_every=128, eval_seeds=[10_000],
                      algo_kwargs={"n_steps": 8, "batch_size": 32})
    train(cfg, tmp_path / "run")
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert meta["k_vehicles"] == 2 and meta["agent_id"] is True
    sc = fe.get_scenario(cfg.scenario)
    policy = TrainedPolicy(sc, tmp_path / "run" / "model.zip")
    # the observations it rebuilds from the state are the adapter's, bit for bit
    venv = FormationSB3VecEnv(sc.id, 1, mode="shared", seed=3, k_vehicles=2, agent_id=True)
    obs = venv.reset()
    s = policy.layout.unpack(venv._ep.state())
    again = policy._obs_layout.build(s["p"], s["v"], s["p_d"], s["v_d"], s["obs_p"], s["obs_v"], s["obs_r"],
                                     s["obs_present"]).reshape(sc.formation.n_vehicles, -1)
    np.testing.assert_array_equal(again, obs)
    assert fe.simulate(sc, policy, seed=0).u.shape[1:] == (sc.formation.n_vehicles, 2)


def test_desynchronised_copies_end_their_first_episodes_apart_as_truncations():
    sid = "Formation-MovingObstacle-v0"
    env = FormationSB3VecEnv(sid, 6, mode="joint", seed=4, desync_starts=True)
    env.reset()
    S = env._ep.core.max_episode_steps
    first_end, actions = {}, np.zeros((6, env.action_space.shape[0]), np.float32)
    for k in range(1, S + 1):
        env.step_async(actions)
        _, _, dones, infos = env.step_wait()
        for r in np.flatnonzero(dones):
            first_end.setdefault(int(r), (k, infos[r]["TimeLimit.truncated"]))
    assert len(first_end) == 6 and all(trunc for _, trunc in first_end.values())
    ends = sorted(k for k, _ in first_end.values())
    assert len(set(ends)) > 1 and ends[0] < S                 # not in lockstep
    assert not env._first.any()                               # later episodes run whole
    # the same seed staggers the same way; held-out episodes are never cut
    again = FormationSB3VecEnv(sid, 6, mode="joint", seed=4, desync_starts=True)
    again.reset()
    np.testing.assert_array_equal(again._cut, env._cut)
    with pytest.raises(fe.InvalidArgumentError, match="held-out"):
        FormationSB3VecEnv(sid, 2, mode="joint", reset_seeds=[1, 2], desync_starts=True)


def test_episode_steps_truncates_training_episodes_but_not_the_held_out_ones():
    from train.run import make_env

    cfg = TrainConfig(scenario="Formation-Free-v0", mode="shared", episode_steps=7, desync_starts=False)
    env, held_out = make_env(cfg, num_envs=2, seed=3), make_env(cfg, num_envs=2, seed=0, reset_seeds=[5, 6])
    N, S = env.N, held_out._ep.core.max_episode_steps
    assert S == fe.get_scenario(cfg.scenario).n_steps > 7
    for venv, length in ((env, 7), (held_out, S)):
        venv.reset()
        ends = []
        for k in range(1, 2 * length + 1):
            venv.step_async(np.zeros((2 * N, 2), np.float32))
            _, _, dones, infos = venv.step_wait()
            if dones.any():
                assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)   # bootstrapped
                ends.append(k)
        assert ends == [length, 2 * length]
    # with desync_starts, the first episode is cut at 1 to episode_steps steps, the later ones at episode_steps
    stagger = make_env(dataclasses.replace(cfg, desync_starts=True), num_envs=8, seed=3)
    stagger.reset()
    assert 1 <= stagger._cut.min() and stagger._cut.max() <= 7 and len(set(stagger._cut)) > 1
    ends = {r: [] for r in range(8)}
    for k in range(1, 16):
        stagger.step_async(np.zeros((8 * N, 2), np.float32))
        dones = stagger.step_wait()[2].reshape(8, N)[:, 0]
        for r in np.flatnonzero(dones):
            ends[int(r)].append(k)
    assert all(e[0] == c and e[1] == c + 7 for (r, e), c in zip(sorted(ends.items()), stagger._cut, strict=True))


def test_the_residual_sees_the_reference_and_pays_for_its_size(tmp_path):
    from train.policies import TrainedPolicy

    sid = "Formation-MovingObstacle-v0"
    free = FormationSB3VecEnv(sid, 2, mode="residual", seed=1)
    paid = FormationSB3VecEnv(sid, 2, mode="residual", seed=1, residual_cost=1.0)
    o1, o2 = free.reset(), paid.reset()
    np.testing.assert_array_equal(o1, o2)                     # the cost changes rewards, not observations
    N, m, u_max, dt = free.N, free.m, free.scenario.u_max, free.scenario.dt
    np.testing.assert_array_equal(o1[:, -N * m:],
                                  (free._ep.infos["reference_action"] / u_max).reshape(2, -1).astype(np.float32))
    act = np.random.default_rng(0).uniform(-1, 1, (2, N * m)).astype(np.float32)
    free.step_async(act)
    paid.step_async(act)
    r1, r2 = free.step_wait()[1], paid.step_wait()[1]
    delta = act.reshape(2, N, m).astype(np.float64) * free.scale
    np.testing.assert_allclose(r1 - r2, dt * np.sum(delta ** 2, axis=(1, 2)), rtol=1e-5)
    np.testing.assert_array_equal(free.step_rewards, paid.step_rewards)      # the game's, for the scores

    cfg = TrainConfig(scenario=sid, mode="residual", num_envs=2, total_steps=64, eval_every=64, checkpoint_every=64,
                      eval_seeds=[10_000], algo_kwargs={"n_steps": 32, "batch_size": 64})
    train(cfg, tmp_path / "run")
    sc = fe.get_scenario(sid)
    trained = TrainedPolicy(sc, tmp_path / "run" / "model.zip")
    untrained = TrainedPolicy(sc, tmp_path / "run" / "untrained" / "model.zip")
    assert json.loads((tmp_path / "run" / "untrained" / "meta.json").read_text())["steps"] == 0
    a, b = fe.simulate(sc, trained, seed=0), fe.simulate(sc, untrained, seed=0)
    assert not np.array_equal(a.u, b.u)                        # one update apart
    # what it rebuilds from the state is the adapter's observation, bit for bit
    venv = FormationSB3VecEnv(sid, 1, mode="residual", seed=3)
    obs = venv.reset()
    s = trained.layout.unpack(venv._ep.state())
    local = trained._obs_layout.build(s["p"], s["v"], s["p_d"], s["v_d"], s["obs_p"], s["obs_v"], s["obs_r"],
                                      s["obs_present"]).reshape(1, -1)
    ref = fe.make_policy(sc.reference_policy, sc).act(venv._ep.state()).u
    np.testing.assert_array_equal(np.concatenate([local, (ref / sc.u_max).reshape(1, -1).astype(np.float32)], 1), obs)

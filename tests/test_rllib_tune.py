"""The RLlib route and the Tune grid: train, checkpoint, survive kill -9, resume, evaluate."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("ray.rllib")
pytest.importorskip("stable_baselines3")

import formation_env as fe  # noqa: E402
from formation_env.suite.evaluate import evaluate  # noqa: E402
from train import action_units  # noqa: E402
from train.rllib_run import RLlibConfig, ScaledActions, algorithm_config  # noqa: E402
from train.rllib_run import main as rllib_main  # noqa: E402
from train.tune_grid import main as tune_main  # noqa: E402

TINY = dict(scenario="Formation-MovingObstacle-v0", num_env_runners=0, train_batch_size=400, minibatch_size=200,
            num_epochs=1, hidden=[16], checkpoint_every=1)


def _write(path, **kw):
    path.write_text(json.dumps({"library": "rllib", **TINY, **kw}))
    return path


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One iteration, killed by SIGKILL right after its checkpoint, then resumed to two."""
    root = tmp_path_factory.mktemp("rllib")
    cfg = _write(root / "cfg.json", iterations=2)
    run = root / "run"
    proc = subprocess.Popen([sys.executable, "-m", "train.rllib_run", "--config", str(cfg), "--out", "run",
                             "--no-progress"], start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, cwd=root)               # a relative --out, as users type
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if (run / "checkpoints" / "iter_000001" / "progress.json").exists():
            break
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_early = not (run / "meta.json").exists()
    assert rllib_main(["--config", str(cfg), "--out", str(run), "--resume", "--no-progress"]) == 0
    return run, killed_early


def test_the_rllib_route_trains_checkpoints_and_resumes_after_kill_9(trained):
    run, killed_early = trained
    assert killed_early, "the kill came after the run had finished: nothing was resumed"
    meta = json.loads((run / "meta.json").read_text())
    assert meta["iteration"] == 2 and meta["env_steps"] > 0 and meta["library"] == "rllib"
    # trained in the reference's unit (train.action_units), recorded for the suite's policy
    assert meta["action_mapping"] == "clip"
    assert meta["action_scale"] == action_units.reference_scale(TINY["scenario"], 0)
    rows = (run / "train.csv").read_text().splitlines()
    assert rows[0].startswith("iteration,") and [r.split(",")[0] for r in rows[1:]] == ["1", "2"]
    assert (run / "model" / "learner_group").is_dir()
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["iter_000001", "iter_000002"]


def test_a_finished_rllib_run_is_left_alone_and_a_changed_config_refused(trained, tmp_path, capsys):
    run, _ = trained
    before = (run / "meta.json").read_text()
    cfg = _write(tmp_path / "cfg.json", iterations=2)
    assert rllib_main(["--config", str(cfg), "--out", str(run), "--resume", "--no-progress"]) == 0
    assert (run / "meta.json").read_text() == before
    other = _write(tmp_path / "other.json", iterations=2, lr=1e-2)
    assert rllib_main(["--config", str(other), "--out", str(run), "--resume", "--no-progress"]) == 2
    assert "['lr'] differ" in capsys.readouterr().err
    assert rllib_main(["--config", str(cfg), "--out", str(run), "--no-progress"]) == 2     # no --resume
    old = tmp_path / "old_run"                       # a run folder of release 0.1: no action unit recorded
    old.mkdir()
    (old / "config.json").write_text(json.dumps({k: v for k, v in json.loads((run / "config.json").read_text()).items()
                                                 if k != "action_scale"}))
    assert rllib_main(["--config", str(cfg), "--out", str(old), "--resume", "--no-progress"]) == 2
    assert "before action_scale" in capsys.readouterr().err
    assert rllib_main(["--config", str(tmp_path / "missing.json"), "--out", str(tmp_path / "x")]) == 2
    for bad in (dict(iterations=0), dict(hidden=[]), dict(num_env_runners=-1), dict(library="sb3"),
                dict(scenario="Formation-Nope-v0"), dict(action_scale=0.0), dict(action_scale="big")):
        with pytest.raises((ValueError, KeyError)):
            RLlibConfig(**{**TINY, **bad})


def test_the_rllib_policy_sees_what_the_env_shows_and_evaluates_by_spec(trained, tmp_path, monkeypatch):
    run, _ = trained
    sc = fe.get_scenario("Formation-MovingObstacle-v0")
    monkeypatch.chdir(run.parent)
    policy = fe.make_policy("rllib:run/model", sc)                          # relative, as users type it
    env = fe.parallel_env(sc.id)
    obs, _ = env.reset(seed=3)
    u = policy.act(env.state()[None]).u[0]
    scale = json.loads((run / "meta.json").read_text())["action_scale"]
    for agent, o in obs.items():
        i = int(agent.split("_")[1])
        # as the env runners acted: the sample clipped to the box ±u_max / scale, times the unit
        a = policy.actions(o[None])[0]
        want = scale * np.minimum(np.maximum(a, -sc.u_max / scale), sc.u_max / scale)
        np.testing.assert_allclose(u[i], want, rtol=1e-6, atol=1e-6)
    rows = evaluate([f"mine=rllib:{run / 'model'}", "zero"], [sc.id], [0], tmp_path, figures=False, progress=False)
    assert rows[0]["policy"] == "mine" and np.isfinite(rows[0]["cost_total"]) and rows[0]["steps"] == 400
    assert "RLlib PPO" in (tmp_path / "summary.md").read_text()


def test_scaled_actions_reach_the_env_times_the_unit_and_pass_pettingzoos_api_test():
    from pettingzoo.test import parallel_api_test

    sid = "Formation-MovingObstacle-v0"
    wrapped, plain = ScaledActions(fe.parallel_env(sid), 0.25), fe.parallel_env(sid)
    box = wrapped.action_space("vehicle_0")
    assert box is wrapped.action_space("vehicle_3") and np.allclose(box.high, 10.0 / 0.25) and box.dtype == np.float32
    rng = np.random.default_rng(0)
    def same(x, y):                      # per-agent dicts of arrays, or of info dicts
        assert x.keys() == y.keys()
        for agent in x:
            if isinstance(x[agent], dict):
                same(x[agent], y[agent])
            else:
                np.testing.assert_array_equal(x[agent], y[agent])

    for x, y in zip(wrapped.reset(seed=5), plain.reset(seed=5), strict=True):
        same(x, y)
    for _ in range(20):
        act = {a: rng.uniform(-8, 8, 2) for a in wrapped.agents}
        for x, y in zip(wrapped.step(act), plain.step({a: 0.25 * u for a, u in act.items()}), strict=True):
            same(x, y)
    with pytest.raises(fe.InvalidArgumentError, match="outside the bound"):
        wrapped.step({a: np.full(2, 41.0) for a in wrapped.agents})          # beyond the box: the env refuses
    with pytest.raises((KeyError, ValueError)):
        wrapped.action_space("vehicle_99")
    with pytest.raises(ValueError):
        ScaledActions(fe.parallel_env(sid), 0.0)
    parallel_api_test(ScaledActions(fe.parallel_env(sid), 0.5), num_cycles=50)


def test_the_rllib_config_clips_to_the_box_without_normalising():
    conf = algorithm_config(RLlibConfig(**TINY, action_scale=0.5))
    assert conf.normalize_actions is False and conf.clip_actions is True
    assert conf.env_config["action_scale"] == 0.5


def test_a_tune_grid_of_two_tiny_sb3_trials_gives_two_run_folders(tmp_path, capsys):
    cfg = tmp_path / "tiny_sb3.json"
    cfg.write_text(json.dumps({"algo": "ppo", "mode": "shared", "num_envs": 2, "total_steps": 256,
                               "eval_every": 256, "checkpoint_every": 256, "eval_seeds": [10_000],
                               "scenario": "Formation-MovingObstacle-v0",
                               "algo_kwargs": {"n_steps": 16, "batch_size": 64, "n_epochs": 1,
                                               "policy_kwargs": {"net_arch": [16]}}}))
    out = tmp_path / "grid"
    assert tune_main(["--configs", str(cfg), "--seeds", "0", "1", "--out", str(out)]) == 0
    folders = sorted(p.name for p in out.iterdir() if p.name != "tune")
    assert folders == ["tiny_sb3-seed0", "tiny_sb3-seed1"]
    for f in folders:
        for name in ("model.zip", "meta.json", "eval.csv", "config.json"):
            assert (out / f / name).exists(), (f, name)
        assert json.loads((out / f / "config.json").read_text())["seed"] == int(f[-1])
    stamp = {f: (out / f / "model.zip").stat().st_mtime_ns for f in folders}
    assert tune_main(["--configs", str(cfg), "--seeds", "0", "1", "--out", str(out)]) == 0    # resumed: finished
    assert {f: (out / f / "model.zip").stat().st_mtime_ns for f in folders} == stamp
    assert tune_main(["--configs", str(tmp_path / "nope.json"), "--seeds", "0", "--out", str(out)]) == 2
    assert "is not a file" in capsys.readouterr().err

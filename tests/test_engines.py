"""The episode function and the engines: rows equal on every engine, kills survived, names refused."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

import formation_env as fe
from formation_env.cli import main as cli
from formation_env.errors import InvalidArgumentError
from formation_env.suite.engines import LocalEngine, list_engines, make_engine, make_tasks
from formation_env.suite.episode import result_fields, timing
from formation_env.suite.evaluate import evaluate, read_rows

GRID = ["Formation-MovingObstacle-v0", "Formation-AppearingSmallObstacle-v0"]
# the reference (it remembers the sides it keeps), a baseline with memory (its random stream),
# the CBF filter (holds a solver module: built in the worker, never pickled)
POLICIES = ["nash-nsb-all", "random", "nash-cbf"]


def RayEngine(**kw):  # noqa: N802 - the engine as the CLI finds it, through its entry point
    return make_engine("ray", **kw)


def _results(rows):
    return [result_fields(r) for r in rows]


@pytest.fixture(scope="module")
def sequential(tmp_path_factory):
    out = tmp_path_factory.mktemp("seq")
    return evaluate(POLICIES, GRID, [0, 1, 2], out, figures=False, progress=False)


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_episode_is_the_suites_row_with_its_timing_apart(sequential):
    row = fe.episode("nash-nsb-all", GRID[0], 1)
    suite_row = next(r for r in sequential if r["policy"] == "nash-nsb-all" and r["scenario"] == GRID[0]
                     and r["seed"] == 1)
    assert result_fields(row) == result_fields(suite_row)
    assert set(row["timing"]) == {"policy_ms_per_step", "episode_seconds"} and timing(row) > 0
    assert "policy_ms_per_step" not in result_fields(row) and "timing" not in result_fields(row)
    labelled = fe.episode("mine=zero", GRID[0], 0)
    assert labelled["policy"] == "mine" and labelled["policy_settings"].endswith("[mine]")


def test_episode_refuses_what_it_cannot_name():
    with pytest.raises(InvalidArgumentError, match="spec string"):
        fe.episode(fe.make_policy, GRID[0], 0)
    for seed in (-1, 1.5, True):
        with pytest.raises(InvalidArgumentError, match="seed"):
            fe.episode("zero", GRID[0], seed)
    with pytest.raises(fe.UnknownPolicyError):
        fe.episode("nash-nsb-al", GRID[0], 0)


def test_two_local_workers_give_the_sequential_rows(tmp_path, sequential):
    rows = evaluate(POLICIES, GRID, [0, 1, 2], tmp_path, figures=False, progress=False, engine=LocalEngine(2))
    assert _results(rows) == _results(sequential)
    # written in the order they finished, returned in suite order
    assert {(r["policy"], r["scenario"], r["seed"]) for r in read_rows(tmp_path / "episodes.jsonl")} == {
        (r["policy"], r["scenario"], r["seed"]) for r in sequential}


def test_ray_gives_the_sequential_rows(tmp_path, sequential, local_ray):
    rows = evaluate(POLICIES, GRID, [0, 1, 2], tmp_path, figures=False, progress=False, engine=RayEngine())
    assert _results(rows) == _results(sequential)
    assert local_ray.is_initialized()                 # a Ray it did not start, it leaves running


def test_a_folder_started_locally_resumes_on_ray_and_back(tmp_path, sequential, local_ray):
    evaluate(POLICIES, GRID, [0], tmp_path, figures=False, progress=False)
    evaluate(POLICIES, GRID, [0, 1], tmp_path, figures=False, progress=False, engine=RayEngine())
    rows = evaluate(POLICIES, GRID, [0, 1, 2], tmp_path, figures=False, progress=False, engine=LocalEngine(2))
    assert _results(rows) == _results(sequential)
    assert len(read_rows(tmp_path / "episodes.jsonl")) == len(sequential)          # nothing run twice


def test_an_sb3_model_gives_the_same_rows_in_workers(tmp_path, local_ray):
    pytest.importorskip("stable_baselines3")
    from train.run import TrainConfig, train

    cfg = TrainConfig(num_envs=2, total_steps=256, eval_every=256, checkpoint_every=256, eval_seeds=[10_000],
                      algo_kwargs={"n_steps": 64, "batch_size": 64, "n_epochs": 1,
                                   "policy_kwargs": {"net_arch": [16]}},
                      scenario="Formation-MovingObstacle-v0")
    train(cfg, tmp_path / "run", progress=False)
    spec = [f"mine=sb3:{tmp_path / 'run' / 'model.zip'}"]
    grid = ["Formation-MovingObstacle-v0"]
    one = evaluate(spec, grid, [0, 1], tmp_path / "a", figures=False, progress=False)
    two = evaluate(spec, grid, [0, 1], tmp_path / "b", figures=False, progress=False, engine=LocalEngine(2))
    ray = evaluate(spec, grid, [0, 1], tmp_path / "c", figures=False, progress=False, engine=RayEngine())
    assert _results(one) == _results(two) == _results(ray)


def test_factories_of_this_process_run_only_in_it(tmp_path):
    mine = {"mine": lambda sc, seed: fe.make_policy("zero", sc, seed)}
    with pytest.raises(InvalidArgumentError, match="factories of this process"):
        evaluate(mine, GRID[:1], [0], tmp_path, figures=False, progress=False, engine=LocalEngine(2))
    rows = evaluate(mine, GRID[:1], [0], tmp_path, figures=False, progress=False)
    assert rows[0]["policy"] == "mine"


def test_a_scenario_registered_in_this_process_alone_travels_to_the_workers(tmp_path):
    import dataclasses

    sc = dataclasses.replace(fe.get_scenario(GRID[0]), id="Formation-OnlyHere-v0", duration=5.0)
    if sc.id not in fe.list_scenarios():
        fe.register(sc)
    rows = evaluate(["zero"], [sc.id], [0, 1], tmp_path, figures=False, progress=False, engine=LocalEngine(2))
    assert [r["steps"] for r in rows] == [50, 50]


def test_tasks_group_a_policy_and_scenario_and_stay_small():
    todo = [(p, s, k) for s in GRID for p in ("a", "b") for k in range(30)]
    tasks = make_tasks(todo, {"a": "zero", "b": "random"}, fe.Perturbation(), workers=2)
    assert sorted((t.policy, t.scenario_id, k) for t in tasks for k in t.seeds) == sorted(
        ({"a": "zero", "b": "random"}[p], s, k) for p, s, k in todo)
    assert all(len({(t.policy, t.scenario_id)}) == 1 and 1 <= len(t.seeds) <= 25 for t in tasks)
    assert len(tasks) >= 8                                   # at least four per worker
    assert len(make_tasks(todo, {"a": "zero", "b": "random"}, fe.Perturbation(), workers=1, most=100)) >= 4


def test_suite_json_records_the_platform_and_a_torn_one_is_named(tmp_path):
    evaluate(["zero"], GRID[:1], [0], tmp_path, figures=False, progress=False)
    manifest = json.loads((tmp_path / "suite.json").read_text())
    (here,) = manifest["platforms"]
    assert here["formation_env"] == fe.__version__ and {"numpy", "scipy", "cpu", "python"} <= set(here)
    (tmp_path / "suite.json").write_text('{"perturbation": {"posi')
    with pytest.raises(InvalidArgumentError, match="not JSON"):
        evaluate(["zero"], GRID[:1], [0], tmp_path, figures=False, progress=False)


def test_engine_arguments_are_checked(capsys):
    for kw in (dict(name="dask"), dict(name="local", address="auto"), dict(name="local", workers=0),
               dict(name="ray", workers=-2), dict(name="ray", address="")):
        with pytest.raises(InvalidArgumentError):
            make_engine(**kw)
    assert cli(["evaluate", "--policies", "zero", "--engine", "local", "--address", "auto", "--out", "x"]) == 2
    assert "--address is for --engine ray" in capsys.readouterr().err
    assert cli(["evaluate", "--policies", "zero", "--engine", "dask", "--out", "x"]) == 2
    assert "engine must be one of ['local', 'ray']" in capsys.readouterr().err
    assert list_engines() == ["local", "ray"]


@pytest.mark.parametrize("engine", [["--engine", "local", "--workers", "2"], ["--engine", "ray", "--workers", "2"]])
def test_a_run_killed_mid_way_resumes_to_the_same_rows(tmp_path, engine):
    if engine[1] == "ray":
        pytest.importorskip("ray")
    out = tmp_path / "suite"
    args = ["evaluate", "--policies", "nash-nsb-all", "random", "--scenarios", *GRID, "--seeds", "6",
            "--out", str(out), "--no-figures"]
    proc = subprocess.Popen([sys.executable, "-m", "formation_env", *args, *engine], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    path = out / "episodes.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if path.exists() and len(read_rows(path)) >= 3:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)               # the evaluator and its workers, at once
    proc.wait()
    kept = read_rows(path)
    assert 3 <= len(kept) < 24, "the kill came too late to test anything"
    assert cli(args) == 0                            # resumed here, in this process
    rows = read_rows(path)
    assert len(rows) == 24 and len({(r["policy"], r["scenario"], r["seed"]) for r in rows}) == 24
    fresh = evaluate(["nash-nsb-all", "random"], GRID, list(range(6)), tmp_path / "fresh", figures=False,
                     progress=False)
    key = lambda r: (r["policy"], r["scenario"], r["seed"])  # noqa: E731
    assert _results(sorted(rows, key=key)) == _results(sorted(fresh, key=key))


def test_one_evaluator_per_folder(tmp_path, capsys):
    from filelock import FileLock

    with FileLock(str(tmp_path / ".lock")):                  # another evaluator holds the folder
        with pytest.raises(InvalidArgumentError, match="being written by another evaluator"):
            evaluate(["zero"], GRID[:1], [0], tmp_path, figures=False, progress=False)
        assert cli(["evaluate", "--policies", "zero", "--scenarios", GRID[0], "--seeds", "1", "--out",
                    str(tmp_path), "--no-figures"]) == 2
        assert "another evaluator" in capsys.readouterr().err
    assert not (tmp_path / "episodes.jsonl").exists()
    assert len(evaluate(["zero"], GRID[:1], [0], tmp_path, figures=False, progress=False)) == 1   # free again
    (tmp_path / "a-file").write_text("")
    assert cli(["evaluate", "--policies", "zero", "--out", str(tmp_path / "a-file"), "--no-figures"]) == 2
    assert "is a file" in capsys.readouterr().err


def test_the_in_process_engine_holds_torch_to_one_thread_and_restores_it():
    torch = pytest.importorskip("torch")
    from formation_env.suite.engines import single_threaded

    torch.set_num_threads(2)
    with single_threaded():
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == 2

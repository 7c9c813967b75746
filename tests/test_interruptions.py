"""kill -9 at random moments: the evaluator and a training run, killed again and again, end as an
uninterrupted run does.

Each attempt is a real subprocess killed (its whole process group) after a random delay drawn
from a fixed seed, so the kills land at start-up, while rows or checkpoints are written, and in
between; the training run's later delays count from its first new checkpoint, so that they land
mid-run however slow the machine is. The next attempt resumes; the last is let finish.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time

import pytest

from formation_env.suite.evaluate import evaluate, read_rows

GRID = ["Formation-StaticObstacle-v0", "Formation-MovingObstacle-v0"]


def kill_at_random(cmd, delays, *, cwd=None, after=None, ready=None, patience=300.0) -> list[str]:
    """Run ``cmd`` once per delay, SIGKILL-ing it then, until an attempt ends by itself; what each
    attempt came to ("killed" or its exit code). ``after()`` is called after each attempt.

    With ``ready``, a delay counts from the first moment ``ready()`` holds in that attempt (polled,
    for at most ``patience`` s), so the kill lands at a moment of the run's own progress however
    slow the machine's start-up is that day.
    """
    outcomes = []
    for delay in delays:
        if outcomes and outcomes[-1] != "killed":
            break
        if after is not None and outcomes:
            after()
        proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                cwd=cwd)
        start = time.monotonic()
        while ready is not None and proc.poll() is None and not ready() and time.monotonic() - start < patience:
            time.sleep(0.05)
        try:
            proc.wait(timeout=delay)
            outcomes.append(str(proc.returncode))
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            outcomes.append("killed")
    return outcomes


def test_the_evaluator_survives_kill_9_at_random_moments(tmp_path):
    out = tmp_path / "suite"
    # enough episodes that an attempt outlives the kill delays (a task of up to 25 seeds runs as one batch,
    # an episode of these policies compiled in a few ms); the kernels compiled here first, so that the
    # attempts load them from the cache instead of spending their time compiling
    seeds = 600
    total = 2 * len(GRID) * seeds
    evaluate(["nash-nsb-all", "zero"], GRID[:1], [0], tmp_path / "warm", figures=False, progress=False)
    args = ["evaluate", "--policies", "nash-nsb-all", "zero", "--scenarios", *GRID, "--seeds", str(seeds),
            "--out", str(out), "--no-figures"]
    rng = random.Random(0)
    counts = []                                               # rows on disk after each killed attempt
    outcomes = kill_at_random([sys.executable, "-m", "formation_env", *args],
                              [rng.uniform(0.8, 3.0) for _ in range(16)],
                              after=lambda: counts.append(len(read_rows(out / "episodes.jsonl"))
                                                          if (out / "episodes.jsonl").exists() else 0))
    print("evaluator attempts:", outcomes, "rows after each kill:", counts)
    assert outcomes.count("killed") >= 3, outcomes
    assert sum(0 < c < total for c in counts) >= 2, counts    # kills that landed while rows were written
    assert set(outcomes) <= {"killed", "0"}, outcomes          # no attempt failed on what a kill left
    done = subprocess.run([sys.executable, "-m", "formation_env", *args], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    rows = read_rows(out / "episodes.jsonl")
    keys = [(r["policy"], r["scenario"], r["seed"]) for r in rows]
    assert len(keys) == len(set(keys)) == total               # every episode once: none lost, none twice
    fresh = evaluate(["nash-nsb-all", "zero"], GRID, list(range(seeds)), tmp_path / "fresh", figures=False,
                     progress=False)
    strip = lambda r: {k: v for k, v in r.items() if k != "timing"}  # noqa: E731
    by_key = {(r["policy"], r["scenario"], r["seed"]): strip(r) for r in rows}
    assert all(by_key[(r["policy"], r["scenario"], r["seed"])] == strip(r) for r in fresh)
    json.loads((out / "suite.json").read_text())              # whole
    assert (out / "summary.md").read_text().startswith("#")


def test_a_training_run_survives_kill_9_at_random_moments(tmp_path):
    pytest.importorskip("stable_baselines3")
    from train.run import checkpoints

    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"scenario": "Formation-StaticObstacle-v0", "num_envs": 2, "total_steps": 12288,
                               "eval_every": 1024, "checkpoint_every": 512, "eval_seeds": [10000, 10001],
                               "algo_kwargs": {"n_steps": 128, "batch_size": 128}}))
    run = tmp_path / "run"
    rng = random.Random(1)
    newest = lambda: checkpoints(run / "checkpoints")[-1][0] if checkpoints(run / "checkpoints") else 0  # noqa: E731
    outcomes, progress = [], []          # how each attempt ended; the newest checkpoint after each kill
    # two kills at a random moment from the start (start-up, or wherever a slow machine has got to),
    # then kills a random moment after the attempt's first new checkpoint: mid-run on any machine
    delays = [rng.uniform(3.0, 8.0) for _ in range(2)] + [rng.uniform(0.0, 2.0) for _ in range(6)]
    for attempt, delay in enumerate(delays):
        flag = ["--resume"] if (run / "config.json").exists() else []
        before = newest()
        ready = None if attempt < 2 else (lambda before=before: newest() > before)
        outcomes += kill_at_random([sys.executable, "-m", "train.run", "--config", str(cfg), "--out", str(run),
                                    "--no-progress", *flag], [delay], cwd=os.getcwd(), ready=ready)
        if outcomes[-1] != "killed":
            break
        found = checkpoints(run / "checkpoints")
        progress.append(found[-1][0] if found else 0)
        time.sleep(0.1)
    print("training attempts:", outcomes, "newest checkpoint after each kill:", progress)
    assert set(outcomes) <= {"killed", "0"}, outcomes
    assert sum(0 < s < 12288 for s in progress) >= 2, progress   # kills that landed mid-run, after progress
    flag = ["--resume"] if (run / "config.json").exists() else []
    done = subprocess.run([sys.executable, "-m", "train.run", "--config", str(cfg), "--out", str(run),
                           "--no-progress", *flag], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert json.loads((run / "meta.json").read_text())["steps"] >= 12288
    lines = (run / "eval.csv").read_text().splitlines()
    steps = [int(ln.split(",")[0]) for ln in lines[1:]]
    assert steps == sorted(set(steps)) and len(lines[0].split(",")) == len(lines[-1].split(","))

"""What a new user meets first: help texts, progress bars, messages, human rendering without a screen."""

from __future__ import annotations

import io
import subprocess
import sys
import warnings

import pytest

import formation_env as fe
from formation_env.cli import main
from formation_env.progress import Progress


def test_help_is_plain_text_with_examples(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "``" not in out and ":class:" not in out and ":mod:" not in out
    assert "formation-env run Formation-MovingObstacle-v0" in out


def test_evaluate_help_lists_every_policy(capsys):
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    out = capsys.readouterr().out
    for name in fe.list_policies():
        assert name in out


def test_version(capsys):
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"formation-env {fe.__version__}"


def test_a_shell_user_is_told_the_command_that_lists_scenarios(capsys):
    assert main(["run", "Formation-Nope-v0"]) == 2
    err = capsys.readouterr().err
    assert "`formation-env list`" in err and "list_scenarios()" not in err and "Traceback" not in err
    with pytest.raises(fe.UnknownScenarioError, match=r"list_scenarios\(\)"):  # Python users get Python
        fe.get_scenario("Formation-Nope-v0")


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.parametrize("enabled, stream, drawn", [(None, io.StringIO, False), (None, FakeTerminal, True),
                                                    (True, io.StringIO, True), (False, FakeTerminal, False)])
def test_progress_bars_draw_on_a_terminal_unless_told(enabled, stream, drawn):
    s = stream()
    with Progress(50, "work", enabled=enabled, stream=s) as bar:
        for _ in range(50):
            bar.update()
    assert bool(s.getvalue()) == drawn
    if drawn:
        assert "50/50" in s.getvalue() and "<" in s.getvalue()  # tqdm's elapsed<remaining: the ETA


def test_training_progress_is_off_in_a_redirected_log(tmp_path):
    pytest.importorskip("stable_baselines3")
    log = tmp_path / "log.txt"
    cfg = tmp_path / "c.json"
    cfg.write_text('{"scenario": "Formation-StaticObstacle-v0", "num_envs": 2, "total_steps": 64, '
                   '"eval_every": 64, "checkpoint_every": 64, "eval_seeds": [10000], "algo_kwargs": {"n_steps": 32}}')
    with log.open("w") as fh:
        subprocess.run([sys.executable, "-m", "train.run", "--config", str(cfg), "--out", str(tmp_path / "run")],
                       stdout=fh, stderr=subprocess.STDOUT, check=True, timeout=600)
    text = log.read_text()
    assert "\r" not in text and "training" not in text.split("trained")[0], text[-500:]


def test_human_rendering_without_a_display_warns_once_and_draws_nothing(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = fe.parallel_env("Formation-StaticObstacle-v0", render_mode="human", reference_info=False)
    env.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(3):
            env.step({a: [0.0, 0.0] for a in env.agents})
    msgs = [str(w.message) for w in caught if "display" in str(w.message)]
    assert len(msgs) == 1 and "rgb_array" in msgs[0]
    assert env.render() is None
    frame = fe.parallel_env("Formation-StaticObstacle-v0", render_mode="rgb_array", reference_info=False)
    frame.reset(seed=0)
    assert frame.render().ndim == 3  # the fallback the warning names does draw

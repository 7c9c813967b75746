"""docs/tutorial_custom.py, the tutorial of docs/tutorial.md, runs from start to end (a short budget)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_tutorial_runs_and_evaluates_its_policy_against_the_reference(tmp_path):
    pytest.importorskip("stable_baselines3")
    env = {**os.environ, "TUTORIAL_OUT": str(tmp_path), "TUTORIAL_STEPS": "4096", "TUTORIAL_SEEDS": "2"}
    done = subprocess.run([sys.executable, str(ROOT / "docs" / "tutorial_custom.py")], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    for name in ("diamond_graph.png", "reference_phase_plane.png", "reference_clearances.png",
                 "ppo_residual/model.zip", "eval/summary.md"):
        assert (tmp_path / name).exists(), name
    rows = [json.loads(line) for line in (tmp_path / "eval" / "episodes.jsonl").read_text().splitlines()]
    assert {r["policy"] for r in rows} == {"nash-nsb-all", "mine", "zero"}
    assert {r["scenario"] for r in rows} == {"Tutorial-Diamond-v0"} and len(rows) == 6
    assert "nash-nsb-all" in done.stdout and "contact-free" in done.stdout

"""Every case of the bad-input harness (tests/bad_input_cases.py) comes out right.

Right is one of the package's errors for a value that must be refused, and a finite result for
one that must be taken; never another exception, NaN, a silent acceptance or a hang.
"""

from __future__ import annotations

import importlib.util
import warnings

import pytest
from bad_input_cases import CASES, outcome_of

HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None


@pytest.mark.parametrize("case", CASES, ids=[f"{c.group} / {c.name}" for c in CASES])
def test_bad_input(case):
    if case.group.startswith("training config") and not HAS_SB3:
        pytest.skip("the train extra is not installed")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        outcome, detail = outcome_of(case, deadline=60)
    assert outcome == ("clear error" if case.expect == "refuse" else "accepted"), f"{outcome}: {detail}"


def test_the_harness_covers_every_class_of_the_audit():
    groups = {c.group.split(".")[0].split(" ")[0] for c in CASES}
    for g in ("Formation", "Obstacle", "RandomObstacles", "Scenario", "Circle", "StraightLine", "Waypoints",
              "NashNSBBCPolicy", "FunctionPolicy", "PettingZoo", "Gymnasium", "vector", "Perturbation", "CLI",
              "training"):
        assert g in groups, g
    assert len(CASES) >= 400

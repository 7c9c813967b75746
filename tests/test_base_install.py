"""The package and its CLI on a base install: no torch, stable-baselines3, ray or TorchRL.

CI installs every extra, so a module-level import of one of them in a path the CLI takes
would pass here and fail a user's ``bash scripts/main.sh``; these runs block the imports.
"""

import subprocess
import sys

import pytest

BLOCK = ("torch", "stable_baselines3", "ray", "torchrl", "tensordict", "sb3_contrib")
PRELUDE = f"import sys\nfor m in {BLOCK!r}: sys.modules[m] = None\n"


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", PRELUDE + code], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("argv", [["policies"], ["list"], ["evaluate", "--help"], ["run", "--help"]])
def test_the_cli_runs_without_the_training_extras(argv):
    out = _run(f"from formation_env.cli import main\nraise SystemExit(main({argv!r}))")
    assert out.returncode == 0, out.stderr[-2000:]


def test_importing_the_package_imports_none_of_them():
    out = _run("import formation_env, formation_env.suite.evaluate\n"
               f"print(sorted(m for m in sys.modules if m.split('.')[0] in {BLOCK!r} and sys.modules[m] is not None))")
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr[-2000:]

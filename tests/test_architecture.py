"""The layout's rules, checked on the import graph: compiled <- sim <- scenarios <- control <- envs <- suite <- cli.

Every ``import`` and ``from ... import`` statement of every module of ``formation_env`` is
read from its syntax tree (lazy imports inside functions included), resolved to a module
name, and checked against the layer rules of ``formation_env/__init__.py``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "formation_env"

#: what each layer may import from the package (besides the shared errors, checks and progress bar)
ALLOWED = {
    "sim": {"sim", "compiled"},                  # the core's per-step costs and distances
    "scenarios": {"sim", "scenarios"},
    "compiled": {"compiled"},                     # kernels on plain arrays: the core and the controllers call them
    "control": {"sim", "scenarios", "compiled", "control"},  # a policy may be built from a registered ID
    "envs": {"sim", "scenarios", "control", "compiled", "envs"},
    "suite": {"sim", "scenarios", "control", "compiled", "envs", "suite"},
}
SHARED = {"errors", "_validate", "progress", "threads"}


def _module_name(path: Path, root: Path = PKG.parent) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, root: Path = PKG.parent) -> set[str]:
    """Absolute names of every module ``path`` (a file under ``root``) imports, at any depth of its code."""
    name = _module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)   # "from . import figures" names a module
    return out


MODULES = sorted(PKG.rglob("*.py"))


def test_the_package_has_its_layers():
    assert set(ALLOWED) <= {p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert len(MODULES) > 30


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_no_module_imports_the_outer_packages_or_torch(path):
    outer = {"baselines", "train", "torch", "stable_baselines3", "ray"}
    bad = {m for m in imports_of(path) if m.split(".")[0] in outer}
    assert not bad, f"{path.relative_to(PKG.parent)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", [p for p in MODULES if p.relative_to(PKG).parts[0] in ALLOWED],
                         ids=lambda p: str(p.relative_to(PKG)))
def test_each_layer_imports_only_the_layers_below_it(path):
    layer = path.relative_to(PKG).parts[0]
    used = {m.split(".")[1] for m in imports_of(path) if m.startswith("formation_env.") and m.count(".") >= 1}
    bad = used - ALLOWED[layer] - SHARED
    assert not bad, f"{path.relative_to(PKG.parent)} (layer {layer}) imports the layer(s) {sorted(bad)}"


def test_the_checker_sees_a_violation(tmp_path):
    """The rule above can fail: a sim module importing the envs is caught.

    The probe lies in a copy of the package's path under ``tmp_path``, not in the package: tests
    running beside this one (``pytest -n``) list and import the package's files.
    """
    fake = tmp_path / "formation_env" / "sim" / "_probe_for_test.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("from ..envs.episode import Episodes\n\ndef f():\n    from ..control import policy\n")
    used = {m.split(".")[1] for m in imports_of(fake, tmp_path) if m.startswith("formation_env.")}
    assert {"envs", "control"} <= used
    assert "formation_env.envs.episode" in imports_of(fake, tmp_path)


def test_importing_formation_env_imports_neither_baselines_nor_train():
    import subprocess
    import sys

    code = ("import sys, formation_env as fe; sc = fe.get_scenario('Formation-Free-v0'); "
            "fe.simulate(sc, fe.make_policy('nash-nsb-all', sc)); "
            "print(sorted(m for m in ('baselines', 'train', 'torch', 'stable_baselines3') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"

"""The baselines' names in the policy registry (entry point ``formation_env.policies``).

``pyproject.toml`` lists :func:`register_policies` under the entry-point group
``formation_env.policies``; ``formation_env`` calls it the first time it looks up a name it
does not know, so ``make_policy("consensus-apf", scenario)`` and ``formation-env evaluate
--policies consensus-apf`` work without importing this package first.
"""

from __future__ import annotations

from formation_env import register_policy

from .cbf import NashCBFPolicy
from .consensus import ConsensusAPFPolicy
from .floors import RandomPolicy, ZeroPolicy


def _consensus(scenario, seed=None):
    return ConsensusAPFPolicy(scenario)


def _cbf(scenario, seed=None):
    return NashCBFPolicy(scenario)


def _zero(scenario, seed=None):
    return ZeroPolicy(scenario)


def _random(scenario, seed=0):
    return RandomPolicy(scenario, seed)


def register_policies() -> None:
    """Register ``consensus-apf``, ``nash-cbf``, ``zero`` and ``random``."""
    register_policy("consensus-apf", _consensus, ConsensusAPFPolicy.description)
    register_policy("nash-cbf", _cbf, NashCBFPolicy.description)
    register_policy("zero", _zero, ZeroPolicy.description)
    register_policy("random", _random, RandomPolicy.description)

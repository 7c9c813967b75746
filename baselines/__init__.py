"""Baseline controllers, each a :class:`formation_env.Policy`, registered by name.

``consensus-apf``, ``nash-cbf``, ``zero`` and ``random`` join the reference presets of the
core (``nash-nsb-all``, ``nash-nsb-leader-3r``, ``nash-nsb-leader-r``, ``nash``) in the
policy registry through the entry point in ``pyproject.toml``:
``formation_env.make_policy("nash-cbf", scenario)`` and ``formation-env evaluate --policies
nash-cbf`` find them.
"""

from __future__ import annotations

from .cbf import CBFParams, CBFSafetyFilter, NashCBFPolicy
from .consensus import ConsensusAPFParams, ConsensusAPFPolicy
from .floors import RandomPolicy, ZeroPolicy

__all__ = ["CBFParams", "CBFSafetyFilter", "ConsensusAPFParams", "ConsensusAPFPolicy", "NashCBFPolicy",
           "RandomPolicy", "ZeroPolicy"]

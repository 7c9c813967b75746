"""Baseline controllers, each with the interface of :class:`formation_env.NashNSBBCPolicy`.

``BASELINES`` maps a name to a factory ``(scenario, seed) -> policy``; the evaluation suite
(``formation-env evaluate --policies ...``) takes these names.
"""

from __future__ import annotations

from collections.abc import Callable

from .base import Policy
from .cbf import CBFParams, CBFSafetyFilter, NashCBFPolicy
from .consensus import ConsensusAPFParams, ConsensusAPFPolicy
from .floors import RandomPolicy, ZeroPolicy
from .reference import reference_policy

#: name -> (factory (scenario, seed) -> policy, one-line description)
BASELINES: dict[str, tuple[Callable, str]] = {
    "nash-nsb-all": (lambda sc, seed: reference_policy(sc, "all"),
                     "reference: Nash + NSB, every vehicle avoids (thesis Fig. 7.6 on)"),
    "nash-nsb-leader-3r": (lambda sc, seed: reference_policy(sc, "leader-3r"),
                           "reference: Nash + NSB, only the leader avoids, d = 3r (Fig. 7.2)"),
    "nash-nsb-leader-r": (lambda sc, seed: reference_policy(sc, "leader-r"),
                          "reference: Nash + NSB, only the leader avoids, d = r (Fig. 7.5)"),
    "nash": (lambda sc, seed: reference_policy(sc, "none"), "Nash formation command, no avoidance"),
    "consensus-apf": (lambda sc, seed: ConsensusAPFPolicy(sc), ConsensusAPFPolicy.description),
    "nash-cbf": (lambda sc, seed: NashCBFPolicy(sc), NashCBFPolicy.description),
    "zero": (lambda sc, seed: ZeroPolicy(sc), ZeroPolicy.description),
    "random": (lambda sc, seed: RandomPolicy(sc, seed), RandomPolicy.description),
}

__all__ = ["BASELINES", "CBFParams", "CBFSafetyFilter", "ConsensusAPFParams", "ConsensusAPFPolicy",
           "NashCBFPolicy", "Policy", "RandomPolicy", "ZeroPolicy", "reference_policy"]

"""The thesis's controller in its three configurations, and the Nash command alone."""

from __future__ import annotations

import dataclasses

from formation_env import InvalidArgumentError, NashNSBBCPolicy, Scenario


def reference_policy(scenario: Scenario, config: str) -> NashNSBBCPolicy:
    """:class:`~formation_env.NashNSBBCPolicy` in one of the thesis's configurations.

    Parameters
    ----------
    scenario : Scenario
    config : {"all", "leader-3r", "leader-r", "none"}
        ``"all"``: every vehicle avoids (thesis Fig. 7.6 onwards); ``"leader-3r"`` and
        ``"leader-r"``: only the leader avoids, with safety radius d = 3r (Fig. 7.2) or
        d = r (Fig. 7.5), whatever the scenario's own setting; ``"none"``: the Nash
        command without any obstacle layer.
    """
    if config == "all":
        return NashNSBBCPolicy(scenario, avoid="all")
    if config in ("leader-3r", "leader-r"):
        factor = 3.0 if config == "leader-3r" else 1.0
        sc = dataclasses.replace(scenario, leader_safety_factor=factor, leader_safety_margin=0.0)
        return NashNSBBCPolicy(sc, avoid="leader")
    if config == "none":
        return NashNSBBCPolicy(scenario, avoid="none")
    raise InvalidArgumentError(f"config must be 'all', 'leader-3r', 'leader-r' or 'none', got {config!r}")

"""The control layer: the policy interface, the policy registry, the game, NSB and the reference.

* :mod:`.policy`: :class:`Policy` (what every controller implements) and :class:`PolicyStep`;
* :mod:`.registry`: policy names and specs (``make_policy("nash-nsb-all", scenario)``);
* :mod:`.game`: the finite-horizon open-loop Nash formation game and its gains;
* :mod:`.nsb`: null-space-based behavioural control of the obstacle task;
* :mod:`.nash_nsb`: the reference controller, its settings and the thesis's presets;
* :mod:`.cooperative`: the cooperative optimum of the players' summed cost (the price of anarchy).

A new controller is one module here (or in your own package) with a :class:`Policy`
subclass, registered by name with :func:`register_policy`.
"""

from .cooperative import CooperativeNSBPolicy, cooperative_gain, cooperative_riccati
from .game import FormationGame, GameSolution
from .nash_nsb import AVOID_MODES, PRESETS, NashNSBBCPolicy, NashNSBParams, scenario_params
from .nsb import NSBParams
from .policy import FunctionPolicy, Policy, PolicyStep, as_policy
from .registry import (
    PolicyEntry,
    default_policies,
    describe_policy,
    list_policies,
    make_policy,
    parse_policy_spec,
    register_policy,
)

__all__ = ["AVOID_MODES", "PRESETS", "CooperativeNSBPolicy", "FormationGame", "FunctionPolicy", "GameSolution",
           "NSBParams",
           "NashNSBBCPolicy", "NashNSBParams", "Policy", "PolicyEntry", "PolicyStep", "as_policy",
           "default_policies", "describe_policy", "list_policies", "make_policy", "parse_policy_spec",
           "register_policy", "scenario_params", "cooperative_gain", "cooperative_riccati"]

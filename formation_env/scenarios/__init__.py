"""Scenario IDs: the registry (:mod:`.registry`) and the registered scenarios (:mod:`.thesis`).

A new scenario is a :class:`~formation_env.Scenario` value passed to :func:`register`; the
package's own are in :mod:`.thesis`.
"""

from .registry import get_scenario, list_scenarios, register, resolve_scenario
from .thesis import BUILTIN_SCENARIOS, THESIS_SCENARIOS

__all__ = ["BUILTIN_SCENARIOS", "THESIS_SCENARIOS", "get_scenario", "list_scenarios", "register", "resolve_scenario"]

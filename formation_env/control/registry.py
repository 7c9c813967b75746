"""The one registry of policies: names and specs that resolve to a :class:`Policy` for a scenario.

A spec is ``[label=]name[:argument]``: ``nash-nsb-all``, ``zero``, ``sb3:runs/x/model.zip``,
``mine=sb3:runs/x/model.zip``. The label (by default the spec without it) names the policy in
results. The reference controller's presets are registered by the core itself
(:mod:`formation_env.control.nash_nsb`); other packages add theirs through the entry-point
group ``formation_env.policies`` in their ``pyproject.toml``::

    [project.entry-points."formation_env.policies"]
    baselines = "baselines.registration:register_policies"

Each entry point is a function of no arguments that calls :func:`register_policy`; they are
loaded the first time a name is not found or the list is asked for, so ``formation_env``
imports none of those packages itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import entry_points

from .._validate import flag, seed_value
from ..errors import ArgumentTypeError, InvalidArgumentError, UnknownPolicyError, did_you_mean
from ..scenarios.registry import resolve_scenario
from .policy import Policy

ENTRY_POINT_GROUP = "formation_env.policies"


@dataclass(frozen=True)
class PolicyEntry:
    """One registered name.

    ``factory(scenario, seed)`` builds the policy, or ``factory(scenario, seed, argument)``
    when ``takes_argument``; ``describe(argument)``, if given, says what such a spec is.
    ``in_default_suite``: whether :func:`default_policies` (the suite run with no
    ``--policies``) includes it (an argument-taking name never is).
    """

    name: str
    factory: Callable
    description: str = ""
    takes_argument: bool = False
    describe: Callable[[str], str] | None = None
    in_default_suite: bool = True


_POLICIES: dict[str, PolicyEntry] = {}
_entry_points_loaded = False


def register_policy(name: str, factory: Callable, description: str = "", *, takes_argument: bool = False,
                    describe: Callable[[str], str] | None = None, in_default_suite: bool = True) -> PolicyEntry:
    """Register ``factory`` under ``name`` (see :class:`PolicyEntry`); returns the entry.

    Raises
    ------
    InvalidArgumentError
        For a name that is empty, holds ``=``, ``:`` or white space, or is registered already.
    """
    if not isinstance(name, str) or not name or any(c in name for c in "=: \t\n"):
        raise InvalidArgumentError(f"policy names are non-empty strings without '=', ':' or spaces, got {name!r}")
    if not callable(factory):
        raise ArgumentTypeError(f"factory must be callable, got {type(factory).__name__}")
    if name in _POLICIES:
        raise InvalidArgumentError(f"policy {name!r} is already registered")
    flag("in_default_suite", in_default_suite)
    entry = _POLICIES[name] = PolicyEntry(name, factory, description, bool(takes_argument), describe,
                                          in_default_suite and not takes_argument)
    return entry


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        ep.load()()


def list_policies() -> list[str]:
    """Every registered policy name (argument-taking ones such as ``sb3`` included)."""
    _load_entry_points()
    return list(_POLICIES)


def default_policies() -> list[str]:
    """The default set of the evaluation suite: the names that need no argument, but those
    registered with ``in_default_suite=False``."""
    return [n for n in list_policies() if _POLICIES[n].in_default_suite]


def parse_policy_spec(spec: str) -> tuple[str, str, str | None]:
    """``(label, name, argument)`` of a spec ``[label=]name[:argument]``.

    Raises
    ------
    InvalidArgumentError
        For an empty label, name or argument.
    """
    if not isinstance(spec, str):
        raise ArgumentTypeError(f"a policy spec must be a str, got {type(spec).__name__}")
    label, eq, target = spec.partition("=")
    if not eq:
        label, target = spec, spec
    name, colon, argument = target.partition(":")
    if not label or not name or (colon and not argument):
        raise InvalidArgumentError(f"policy spec {spec!r} is not of the form [label=]name[:argument], "
                                   f"e.g. 'zero', 'sb3:runs/x/model.zip' or 'mine=sb3:runs/x/model.zip'")
    return label, name, argument if colon else None


def policy_entry(name: str) -> PolicyEntry:
    """The entry of a registered name; loads the entry points if it is not known yet."""
    if name not in _POLICIES:
        _load_entry_points()
    try:
        return _POLICIES[name]
    except KeyError:
        raise UnknownPolicyError(f"no policy {name!r} is registered.{did_you_mean(name, _POLICIES)} Known: "
                                 f"{', '.join(_POLICIES)}") from None


def check_policy_spec(spec: str) -> tuple[str, PolicyEntry, str | None]:
    """``(label, entry, argument)`` of a spec that names a registered policy correctly.

    Raises
    ------
    UnknownPolicyError
        For a name nobody registered (with the closest ones).
    InvalidArgumentError
        For a spec that is malformed, an argument given to a name that takes none, or one missing.
    """
    label, name, argument = parse_policy_spec(spec)
    entry = policy_entry(name)
    if entry.takes_argument and argument is None:
        raise InvalidArgumentError(f"policy {name!r} needs an argument: {name}:<argument>")
    if not entry.takes_argument and argument is not None:
        raise InvalidArgumentError(f"policy {name!r} takes no argument, got {spec!r}")
    return label, entry, argument


def make_policy(spec: str, scenario, seed: int | None = 0) -> Policy:
    """The policy a spec names, built for ``scenario`` (a Scenario or a registered ID); its
    ``name`` is the spec's label.

    Raises
    ------
    UnknownPolicyError, InvalidArgumentError
        As :func:`check_policy_spec`; and whatever the policy's constructor refuses.
    """
    label, entry, argument = check_policy_spec(spec)
    name = entry.name
    scenario = resolve_scenario(scenario)
    seed = seed_value("seed", seed)
    policy = entry.factory(scenario, seed, argument) if entry.takes_argument else entry.factory(scenario, seed)
    if not isinstance(policy, Policy):
        raise ArgumentTypeError(f"the factory of policy {name!r} returned a {type(policy).__name__}, "
                        "not a formation_env.Policy")
    policy.name = label
    return policy


def describe_policy(spec: str) -> str:
    """One line saying what a spec is (for the reports)."""
    _, name, argument = parse_policy_spec(spec)
    entry = policy_entry(name)
    if argument is not None and entry.describe is not None:
        return entry.describe(argument)
    return entry.description

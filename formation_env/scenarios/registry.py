"""The one registry of scenario IDs: :func:`register` makes an ID work everywhere at once.

``register(scenario)`` records the scenario and registers its ID with Gymnasium, with string
entry points (nothing of the environment layer is imported here): ``gym.make(ID)`` builds
:class:`~formation_env.envs.gym_env.FormationEnv`, ``gym.make_vec(ID, num_envs=B,
vectorization_mode="vector_entry_point")`` builds
:class:`~formation_env.envs.vector_env.FormationVectorEnv`, and ``parallel_env(ID)``,
``simulate`` and the ``formation-env`` command look the ID up here. Without importing
``formation_env`` first, use ``gym.make("formation_env:Formation-MovingObstacle-v0")``.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
from gymnasium.envs.registration import parse_env_id

from ..errors import ArgumentTypeError, InvalidArgumentError, UnknownScenarioError, did_you_mean, reject_unknown
from ..sim.scenario import Scenario

_REGISTRY: dict[str, Scenario] = {}


def register(scenario: Scenario) -> Scenario:
    """Add ``scenario`` under its ID, here and in Gymnasium's registry; returns it.

    IDs are parsed as Gymnasium parses them (``[namespace/]Name-v<version>``); a version is
    required, so that a change of behaviour can bump it.

    Raises
    ------
    InvalidArgumentError
        For an ID Gymnasium cannot parse, one without a version, or one already registered.
    """
    if not isinstance(scenario, Scenario):
        raise ArgumentTypeError(f"register() takes a Scenario, got {type(scenario).__name__}")
    sid = scenario.id
    try:
        _, _, version = parse_env_id(sid)
    except gym.error.Error as exc:
        raise InvalidArgumentError(f"scenario ID {sid!r} is not a Gymnasium ID ([namespace/]Name-v<version>, "
                                   f"e.g. 'Formation-Wide-v0'): {exc}") from None
    if version is None:
        raise InvalidArgumentError(f"scenario ID {sid!r} needs a version, e.g. {sid + '-v0'!r}")
    if sid in _REGISTRY or sid in gym.registry:
        raise InvalidArgumentError(f"scenario {sid!r} is already registered")
    gym.register(
        id=sid,
        entry_point="formation_env.envs.gym_env:FormationEnv",
        vector_entry_point="formation_env.envs.vector_env:FormationVectorEnv",
        max_episode_steps=scenario.n_steps,
        kwargs={"scenario": sid},
    )
    _REGISTRY[sid] = scenario
    return scenario


def list_scenarios() -> list[str]:
    """Every registered scenario ID, in registration order."""
    return list(_REGISTRY)


#: where the known IDs are; the CLI shows its own command instead
LIST_HINT = "formation_env.list_scenarios()"


def get_scenario(scenario_id: str, **overrides) -> Scenario:
    """The registered scenario ``scenario_id``, optionally with fields replaced.

    Raises
    ------
    UnknownScenarioError
        For an unknown ID, with the closest registered IDs.
    TypeError
        For an override that is not a field of :class:`Scenario`.
    """
    if not isinstance(scenario_id, str):
        raise ArgumentTypeError(f"scenario_id must be a str, got {type(scenario_id).__name__}")
    try:
        sc = _REGISTRY[scenario_id]
    except KeyError:
        raise UnknownScenarioError(
            f"no scenario {scenario_id!r} is registered.{did_you_mean(scenario_id, _REGISTRY)} "
            f"Known IDs: {LIST_HINT}"
        ) from None
    if overrides:
        reject_unknown("scenario field", overrides, [f.name for f in dataclasses.fields(Scenario)
                                                     if f.name != "id"])
        sc = dataclasses.replace(sc, **overrides)
    return sc


def resolve_scenario(scenario) -> Scenario:
    """A Scenario from a registered ID or a Scenario."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str):
        return get_scenario(scenario)
    raise ArgumentTypeError(f"scenario must be a registered ID or a Scenario, got {type(scenario).__name__}")

"""Registers every scenario ID with Gymnasium (run once, when ``formation_env`` is imported).

``gym.make(ID)`` then builds :class:`~formation_env.gym_env.FormationEnv` and
``gym.make_vec(ID, num_envs=B, vectorization_mode="vector_entry_point")`` builds
:class:`~formation_env.vector_env.FormationVectorEnv`. Without importing ``formation_env``
first, use ``gym.make("formation_env:Formation-MovingObstacle-v0")``.
"""

from __future__ import annotations

import gymnasium as gym

from .scenarios import get_scenario, list_scenarios


def register_all() -> None:
    """Register every scenario that Gymnasium does not know yet."""
    for sid in list_scenarios():
        if sid in gym.registry:
            continue
        gym.register(
            id=sid,
            entry_point="formation_env.gym_env:FormationEnv",
            vector_entry_point="formation_env.vector_env:FormationVectorEnv",
            max_episode_steps=get_scenario(sid).n_steps,
            kwargs={"scenario": sid},
        )

"""The Gymnasium environment of every scenario: joint control of the whole team.

>>> import gymnasium as gym, formation_env
>>> env = gym.make("Formation-MovingObstacle-v0")
>>> obs, info = env.reset(seed=0)            # obs: the global state (float64)
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Action ``Box(-u_max, u_max, (N, m))``: every vehicle's acceleration, or with
``action_mode="residual"`` a correction added to the reference controller's command (the
sum is then limited to ±u_max, the actuator bound). Reward: the team's summed reward of
:mod:`formation_env.envs.episode`.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .._validate import seed_value
from ..errors import InvalidArgumentError, ShapeError
from .episode import Episodes
from .options import check_reset_options, make_options
from .rendering import RENDER_MODES, LazyRenderer

ACTION_MODES = ("absolute", "residual")


def check_action_mode(action_mode: str) -> bool:
    """True for "residual"; refuses anything but the two modes."""
    if action_mode not in ACTION_MODES:
        raise InvalidArgumentError(f"action_mode must be one of {ACTION_MODES}, got {action_mode!r}")
    return action_mode == "residual"


def joint_spaces(episodes: Episodes) -> tuple[spaces.Box, spaces.Box]:
    """Action (N, m) and observation (the global state) spaces of one joint-control env."""
    sc, f = episodes.scenario, episodes.scenario.formation
    return (spaces.Box(-sc.u_max, sc.u_max, (f.n_vehicles, f.dim), np.float32),
            spaces.Box(-np.inf, np.inf, (episodes.core.layout.dim,), np.float64))


def team_info(infos: dict[str, np.ndarray], row) -> dict:
    """The infos of one row as plain per-vehicle arrays."""
    return {k: v[row] for k, v in infos.items()}  # fresh arrays every step


class FormationEnv(gym.Env):
    """Joint control of the formation (see the module docstring).

    Parameters
    ----------
    scenario : str or Scenario
    action_mode : {"absolute", "residual"}
    render_mode : {"human", "rgb_array"} or None
    **options
        The options of :class:`~formation_env.envs.options.EnvOptions`.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(self, scenario, *, action_mode: str = "absolute", render_mode: str | None = None,
                 **options) -> None:
        self.residual = check_action_mode(action_mode)
        self.action_mode = action_mode
        self.options = make_options(options, also=("action_mode", "render_mode"))
        self._ep = Episodes(scenario, 1, self.options, need_reference=self.residual)
        sc = self.scenario = self._ep.scenario
        self.metadata = dict(self.metadata, render_fps=round(1.0 / sc.dt))
        self._renderer = LazyRenderer(self._ep, render_mode, self.metadata["render_fps"])  # checks the mode
        self.render_mode = render_mode
        self.action_space, self.observation_space = joint_spaces(self._ep)
        self._ended = False  # the episode terminated or was truncated: only reset() may follow

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        check_reset_options(options)
        super().reset(seed=seed_value("seed", seed))
        self._ep.reset(rngs=[self.np_random])
        self._ended = False
        return self._ep.state()[0], team_info(self._ep.infos, 0)

    def step(self, action):
        if self._ended:  # (a step before any reset is refused by Episodes.step)
            raise InvalidArgumentError("the episode has ended (terminated or truncated): call reset() first")
        try:
            shape = np.shape(action)
        except ValueError:  # ragged lists
            raise ShapeError(f"action must have shape {self.action_space.shape}, got a ragged list") from None
        if shape != self.action_space.shape:
            raise ShapeError(f"action must have shape {self.action_space.shape} (vehicles, axes), got {shape}")
        rewards, terminated, truncated = self._ep.step(np.asarray(action)[None], residual=self.residual)
        if terminated[0] or truncated[0]:
            self._ended = True
        if self.render_mode == "human":
            self.render()
        info = team_info(self._ep.infos, 0)
        info["vehicle_rewards"] = rewards[0].copy()
        return self._ep.state()[0], float(rewards[0].sum()), bool(terminated[0]), bool(truncated[0]), info

    def render(self):
        return self._renderer.frame()

    def close(self) -> None:
        if getattr(self, "_renderer", None) is not None:  # a constructor that refused its input made none
            self._renderer.close()

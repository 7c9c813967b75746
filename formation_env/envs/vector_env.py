"""The batched vector environment: B copies of a scenario in one array computation.

>>> envs = gym.make_vec("Formation-MovingObstacle-v0", num_envs=64,
...                     vectorization_mode="vector_entry_point")

Not B Python env objects: one :class:`~formation_env.sim.core.BatchCore` steps every copy.
Autoreset follows Gymnasium's default next-step mode: the step after a sub-env ends resets
it, ignores its action and returns its first observation with reward 0 and
``terminated = truncated = False``. ``reset(seed=s)`` seeds sub-env i with ``s + i``, so it
reproduces a single env reset with that seed, bit for bit.
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..errors import InvalidArgumentError
from .episode import Episodes
from .gym_env import check_action_mode, joint_spaces
from .options import check_reset_options, make_options
from .rendering import RENDER_MODES, LazyRenderer


class FormationVectorEnv(VectorEnv):
    """B copies of one scenario with joint control, stepped together.

    Parameters
    ----------
    num_envs : int
    scenario : str or Scenario
    action_mode : {"absolute", "residual"}
    render_mode : {"rgb_array", "human"} or None
        Renders sub-env 0.
    **options
        The options of :class:`~formation_env.envs.options.EnvOptions`.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, scenario, action_mode: str = "absolute",
                 render_mode: str | None = None, **options) -> None:
        self.residual = check_action_mode(action_mode)
        self.action_mode = action_mode
        self.options = make_options(options, also=("action_mode", "render_mode"))
        self._ep = Episodes(scenario, num_envs, self.options, need_reference=self.residual)
        sc = self.scenario = self._ep.scenario
        self.num_envs = self._ep.core.B
        self.metadata = dict(self.metadata, render_fps=round(1.0 / sc.dt))
        self._renderer = LazyRenderer(self._ep, render_mode, self.metadata["render_fps"])  # checks the mode
        self.render_mode = render_mode
        self.single_action_space, self.single_observation_space = joint_spaces(self._ep)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, bool)

    def reset(self, *, seed=None, options: dict | None = None):
        check_reset_options(options)
        B = self.num_envs
        if seed is None:
            seeds = [None] * B
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(B)]
        elif isinstance(seed, (list, tuple, np.ndarray)):
            seeds = list(seed)
            if len(seeds) != B:
                raise InvalidArgumentError(f"seed must be an int, None or a list of {B} seeds, got {len(seeds)}")
        else:
            raise InvalidArgumentError(f"seed must be an int >= 0, None or a list of {B} seeds, got {seed!r}")
        self._ep.reset(seeds=seeds)
        self._autoreset[:] = False
        return self._ep.state(), self._infos()

    def step(self, actions):
        again = self._autoreset.copy()
        rewards, terminated, truncated = self._ep.step(actions, residual=self.residual)
        team = rewards.sum(axis=1)
        if again.any():  # next-step autoreset: these rows start over; their action is ignored
            rows = np.flatnonzero(again)
            self._ep.reset(rows)
            team[rows] = 0.0
            terminated[rows] = False
            truncated[rows] = False
        self._autoreset = terminated | truncated
        infos = self._infos()
        infos["vehicle_rewards"] = np.where(again[:, None], 0.0, rewards)
        if self.render_mode == "human":
            self.render()
        return self._ep.state(), team, terminated, truncated, infos

    def _infos(self) -> dict:
        out = dict(self._ep.infos)  # fresh arrays every step
        for k in list(out):
            out["_" + k] = np.ones(self.num_envs, bool)
        return out

    def render(self):
        return self._renderer.frame()

    def close_extras(self, **kwargs) -> None:
        if getattr(self, "_renderer", None) is not None:  # a constructor that refused its input made none
            self._renderer.close()

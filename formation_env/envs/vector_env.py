"""The batched vector environment: B copies of a scenario in one array computation.

>>> envs = gym.make_vec("Formation-MovingObstacle-v0", num_envs=64,
...                     vectorization_mode="vector_entry_point")

Not B Python env objects: one :class:`~formation_env.sim.core.BatchCore` steps every copy.
``reset(seed=s)`` seeds sub-env i with ``s + i``, so it reproduces a single env reset with that
seed, bit for bit. Autoreset follows Gymnasium's three modes (``autoreset_mode=``):

* ``NEXT_STEP`` (default): the step after a sub-env ends resets it, ignores its action and
  returns its first observation with reward 0 and ``terminated = truncated = False``.
* ``SAME_STEP``: the step that ends a sub-env resets it too; it returns the new episode's first
  observation, the ending step's reward and flags, and the last observation and infos in
  ``infos["final_obs"]`` and ``infos["final_info"]`` (rows marked by ``infos["_final_obs"]``).
* ``DISABLED``: nothing resets by itself; ``reset(options={"reset_mask": mask})`` starts new
  episodes in the rows of ``mask`` only (TorchRL's preferred mode), and stepping a sub-env
  that has ended is refused.
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..errors import ArgumentTypeError, InvalidArgumentError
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
    autoreset_mode : gymnasium.vector.AutoresetMode or its value, optional
        ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED`` (the module docstring).
    **options
        The options of :class:`~formation_env.envs.options.EnvOptions`.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, scenario, action_mode: str = "absolute",
                 render_mode: str | None = None, autoreset_mode=AutoresetMode.NEXT_STEP, **options) -> None:
        self.residual = check_action_mode(action_mode)
        self.action_mode = action_mode
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.options = make_options(options, also=("action_mode", "render_mode", "autoreset_mode"))
        self._ep = Episodes(scenario, num_envs, self.options, need_reference=self.residual)
        sc = self.scenario = self._ep.scenario
        self.num_envs = self._ep.core.B
        self.metadata = dict(self.metadata, render_fps=round(1.0 / sc.dt), autoreset_mode=self.autoreset_mode)
        self._renderer = LazyRenderer(self._ep, render_mode, self.metadata["render_fps"])  # checks the mode
        self.render_mode = render_mode
        self.single_action_space, self.single_observation_space = joint_spaces(self._ep)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, bool)

    def reset(self, *, seed=None, options: dict | None = None):
        mask = None
        if self.autoreset_mode == AutoresetMode.DISABLED and options and "reset_mask" in options:
            options = dict(options)
            mask = self._reset_mask(options.pop("reset_mask"))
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
        if mask is not None and self._ep.started:     # only these rows start over
            rows = np.flatnonzero(mask)
            if rows.size:
                self._ep.reset(rows, seeds=[seeds[r] for r in rows])
            self._autoreset[rows] = False
            return self._ep.state(), self._infos()
        self._ep.reset(seeds=seeds)
        self._autoreset[:] = False
        return self._ep.state(), self._infos()

    def _reset_mask(self, mask) -> np.ndarray:
        arr = np.asarray(mask)
        if arr.dtype != bool or arr.shape != (self.num_envs,):
            raise ArgumentTypeError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), got "
                                    f"{arr.dtype} of shape {arr.shape}")
        return arr

    def step(self, actions):
        if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise InvalidArgumentError(
                f"sub-envs {np.flatnonzero(self._autoreset).tolist()} have ended and autoreset_mode is DISABLED: "
                "start them again with reset(options={'reset_mask': mask}) before the next step")
        next_step = self.autoreset_mode == AutoresetMode.NEXT_STEP
        again = self._autoreset.copy() if next_step else np.zeros_like(self._autoreset)
        rewards, terminated, truncated = self._ep.step(actions, residual=self.residual)
        team = rewards.sum(axis=1)
        if again.any():  # next-step autoreset: these rows start over; their action is ignored
            rows = np.flatnonzero(again)
            self._ep.reset(rows)
            team[rows] = 0.0
            terminated[rows] = False
            truncated[rows] = False
        self._autoreset = terminated | truncated
        final = None
        if self.autoreset_mode == AutoresetMode.SAME_STEP and self._autoreset.any():
            # the ending step's observation and infos go to final_obs / final_info; the rows start over
            final = (self._ep.state(), self._infos(), self._autoreset.copy())
            self._ep.reset(np.flatnonzero(self._autoreset))
            self._autoreset[:] = False
        infos = self._infos()
        infos["vehicle_rewards"] = np.where(again[:, None], 0.0, rewards)
        if final is not None:
            last, last_infos, ended = final
            last_infos["vehicle_rewards"] = rewards
            infos["final_obs"] = np.where(ended[:, None], last, 0.0).astype(last.dtype)
            infos["_final_obs"] = ended
            infos["final_info"] = {k: v for k, v in last_infos.items() if not k.startswith("_")}
            infos["final_info"].update({"_" + k: ended for k in infos["final_info"]})
            infos["_final_info"] = ended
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


def _autoreset_mode(mode) -> AutoresetMode:
    """An :class:`~gymnasium.vector.AutoresetMode` from itself or its value (``"SameStep"``)."""
    if isinstance(mode, AutoresetMode):
        return mode
    for m in AutoresetMode:
        if mode == m.value or mode == m.name:
            return m
    raise InvalidArgumentError(f"autoreset_mode must be one of {[m.name for m in AutoresetMode]} (or their values "
                               f"{[m.value for m in AutoresetMode]}), got {mode!r}")

"""Every scenario as a BenchMARL task (the ``benchmarl`` extra).

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from train.benchmarl_task import formation_task

    task = formation_task("Formation-RandomObstacles-v0")
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
               critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=ExperimentConfig.get_from_yaml()).run()

or ``python -m train.benchmarl_run`` (:mod:`train.benchmarl_run`). An env of the task is TorchRL's
``PettingZooWrapper`` of ``formation_env.parallel_env(scenario)``, shaped as the rest of ``train``
shapes what a learner meets:

* one group, ``"agents"``, holding every vehicle: BenchMARL shares a group's actor parameters,
  so this is parameter sharing, as ``train.run``'s ``shared`` mode;
* actions in units of ``action_scale`` m/s^2 (:mod:`train.action_units`; default ``"reference"``),
  the box ``±u_max / action_scale``;
* the reward is the game's own cost with each contact vehicle-step priced from the reference
  (:func:`train.objective.priced_penalty`), so no contact-making behaviour wins; ``formation_task``
  checks that the reference beats the floors under it (:mod:`train.objective`);
* the ``"state"`` entry, which MAPPO's and MASAC's centralised critics read and the actors do
  not, is the global state in the team's frame (:func:`train.features.critic_features` without
  the vehicle's index: the errors, the obstacles relative to the leader's slot, the reference's
  acceleration), not the raw state, whose absolute positions and time grow along an episode;
* float64 entries are cast to float32 (BenchMARL's networks are float32), and actions are
  clipped to the box, as SB3 clips them: :mod:`train.benchmarl_run` gives PPO an unsquashed
  Gaussian, so that its exploration is in the reference's units (BenchMARL's default, a tanh
  squashed onto the box, would explore over the whole ``±u_max``, the ill-conditioning
  :mod:`train.action_units` removes). Its SAC and DDPG squash onto the box.

Only continuous-action algorithms apply (:data:`ALGORITHMS`); BenchMARL's Q-learners (IQL, VDN,
QMIX) need discrete actions.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from benchmarl.environments.common import TaskClass
from gymnasium import spaces
from pettingzoo.utils.wrappers import BaseParallelWrapper

import formation_env as fe
from formation_env._validate import positive

from . import action_units, objective
from .action_units import ScaledActions
from .features import critic_features

#: BenchMARL's algorithms with continuous actions, by the name the CLI takes
ALGORITHMS = ("mappo", "ippo", "masac", "isac", "maddpg", "iddpg")
#: the one group every vehicle is in
GROUP = "agents"


class TeamFrameState(BaseParallelWrapper):
    """A parallel env whose :meth:`state` is the team's-frame state of :func:`train.features.critic_features`."""

    def __init__(self, env) -> None:
        super().__init__(env)
        self._layout = env.unwrapped._ep.core.layout
        self._leader = env.unwrapped.scenario.formation.leader
        n = len(env.possible_agents)
        self._dim = critic_features(np.zeros((1, self._layout.dim)), self._layout, self._leader).shape[1] - n
        self.state_space = spaces.Box(-np.inf, np.inf, (self._dim,), np.float32)

    def state(self) -> np.ndarray:
        return critic_features(self.env.state()[None], self._layout, self._leader)[0, :self._dim]


def make_env(scenario: str, action_scale: float, collision_penalty: float):
    """The PettingZoo parallel env a task's TorchRL env wraps (see the module docstring)."""
    positive("action_scale", action_scale)
    env = fe.parallel_env(scenario, reference_info=False, collision_penalty=collision_penalty)
    return TeamFrameState(ScaledActions(env, action_scale))


class FormationTask(TaskClass):
    """A BenchMARL task of one scenario; ``config``: ``scenario``, ``action_scale``, ``collision_penalty``."""

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        from torchrl.envs import PettingZooWrapper
        from torchrl.envs.libs.pettingzoo import MarlGroupMapType

        if not continuous_actions:
            raise fe.InvalidArgumentError("formation_env's actions are accelerations: use a continuous-action "
                                          f"algorithm ({', '.join(ALGORITHMS)})")
        cfg = copy.deepcopy(self.config)
        return lambda: PettingZooWrapper(env=make_env(cfg["scenario"], cfg["action_scale"], cfg["collision_penalty"]),
                                         return_state=True, group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
                                         seed=seed, device=device)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env) -> bool:
        return False

    def max_steps(self, env) -> int:
        return fe.get_scenario(self.config["scenario"]).n_steps

    def group_map(self, env) -> dict:
        return env.group_map

    def observation_spec(self, env):
        spec = env.observation_spec.clone()
        for group in self.group_map(env):
            for key in list(spec[group].keys()):
                if key != "observation":
                    del spec[group][key]
        del spec["state"]
        return spec

    def state_spec(self, env):
        from torchrl.data import Composite

        return Composite({"state": env.observation_spec["state"].clone()})

    def info_spec(self, env):
        return None

    def action_mask_spec(self, env):
        return None

    def action_spec(self, env):
        return env.full_action_spec

    def get_env_transforms(self, env) -> list:
        from torchrl.envs import ClipTransform, DoubleToFloat

        # an unsquashed Gaussian (PPO here, as SB3's) may sample beyond the box: clipped to it, as SB3 clips
        bound = fe.get_scenario(self.config["scenario"]).u_max / self.config["action_scale"]
        return [DoubleToFloat(), ClipTransform(in_keys_inv=[(GROUP, "action")], low=-bound, high=bound)]

    @staticmethod
    def env_name() -> str:
        return "formation_env"


@dataclass(frozen=True)
class TaskSettings:
    """What :func:`formation_task` resolved: the unit, the priced penalty and the objective check."""

    action_scale: float
    collision_penalty: float
    check: objective.ObjectiveCheck


def formation_task(scenario: str, *, action_scale="reference", collision_penalty: float | None = None,
                   seed: int = 0, check_objective: bool = True) -> FormationTask:
    """The BenchMARL task of ``scenario``, its unit and penalty resolved as :mod:`train.run` resolves them.

    ``collision_penalty=None`` prices a contact from the reference; the task is refused when, under
    the penalty, a floor (``zero``, ``nash``) out-returns the reference on the training
    distribution (``check_objective=False`` builds it anyway). :func:`settings` of the task
    gives what was resolved.
    """
    sc = fe.get_scenario(scenario)
    scale = action_units.resolve(action_scale, sc.id, seed)
    aim = objective.check(sc.id, "cost", collision_penalty, seed)
    if check_objective and not aim.passed:
        raise fe.InvalidArgumentError("under this collision penalty a floor beats the reference on the training "
                                      "distribution:\n" + aim.summary() + "\nuse collision_penalty None (priced)")
    task = FormationTask(name=sc.id, config={"scenario": sc.id, "action_scale": scale,
                                             "collision_penalty": aim.collision_penalty})
    task.settings = TaskSettings(scale, aim.collision_penalty, aim)
    return task

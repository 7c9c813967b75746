"""Every scenario as a BenchMARL task (the ``benchmarl`` extra).

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from train.benchmarl_task import formation_task

    task = formation_task("Formation-RandomObstacles-v0")
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
               critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=ExperimentConfig.get_from_yaml()).run()

or ``python -m train.benchmarl_run`` (:mod:`train.benchmarl_run`). A task's env is
:class:`train.torchrl_env.FormationTorchRLEnv`: BenchMARL's copies of the scenario in one batch
of the batched core (TorchRL's ``PettingZooWrapper`` in a ``SerialEnv`` would step them one at
a time; ``benchmarks/torchrl_env.py`` times both), shaped as the rest of ``train`` shapes what a
learner meets:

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
* actions are clipped to the box, as SB3 clips them: :mod:`train.benchmarl_run` gives PPO an
  unsquashed Gaussian, so that its exploration is in the reference's units (BenchMARL's default, a tanh
  squashed onto the box, would explore over the whole ``±u_max``, the ill-conditioning
  :mod:`train.action_units` removes). Its SAC and DDPG squash onto the box.

Only continuous-action algorithms apply (:data:`ALGORITHMS`); BenchMARL's Q-learners (IQL, VDN,
QMIX) need discrete actions.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

from benchmarl.environments.common import TaskClass

import formation_env as fe

from . import action_units, objective
from .torchrl_env import GROUP

#: BenchMARL's algorithms with continuous actions, by the name the CLI takes
ALGORITHMS = ("mappo", "ippo", "masac", "isac", "maddpg", "iddpg")


class FormationTask(TaskClass):
    """A BenchMARL task of one scenario; ``config``: ``scenario``, ``action_scale``, ``collision_penalty``."""

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        from .torchrl_env import FormationTorchRLEnv

        if not continuous_actions:
            raise fe.InvalidArgumentError("formation_env's actions are accelerations: use a continuous-action "
                                          f"algorithm ({', '.join(ALGORITHMS)})")
        cfg = copy.deepcopy(self.config)

        def make():
            env = FormationTorchRLEnv(cfg["scenario"], num_envs, action_scale=cfg["action_scale"],
                                      collision_penalty=cfg["collision_penalty"], device=device)
            env.set_seed(seed)
            return env
        return make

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

    # BenchMARL reads the specs of one copy (a group's shape is its number of agents)
    def observation_spec(self, env):
        spec = env.full_observation_spec_unbatched.clone()
        del spec["state"]
        return spec

    def state_spec(self, env):
        from torchrl.data import Composite

        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def info_spec(self, env):
        return None

    def action_mask_spec(self, env):
        return None

    def action_spec(self, env):
        return env.full_action_spec_unbatched

    def get_env_transforms(self, env) -> list:
        from torchrl.envs import ClipTransform

        # an unsquashed Gaussian (PPO here, as SB3's) may sample beyond the box: clipped to it, as SB3 clips
        bound = fe.get_scenario(self.config["scenario"]).u_max / self.config["action_scale"]
        return [ClipTransform(in_keys_inv=[(GROUP, "action")], low=-bound, high=bound)]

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

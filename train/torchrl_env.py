"""The batched core as one TorchRL env in the multi-agent layout TorchRL and BenchMARL use.

``FormationTorchRLEnv(scenario, num_envs)`` has batch size ``(num_envs,)`` and steps every copy
in one call of :class:`formation_env.envs.episode.Episodes` (no Python loop over copies, where
TorchRL's ``PettingZooWrapper`` in a ``SerialEnv`` steps one copy at a time). Its entries:

* ``("agents", "observation")`` (B, N, obs_dim): every vehicle's local observation;
* ``"state"`` (B, S): the copy's global state in the team's frame
  (:func:`train.features.critic_features` without the vehicle's index), for centralised critics;
* ``("agents", "action")`` (B, N, m): accelerations in units of ``action_scale`` m/s^2, in the box
  ``±u_max / action_scale`` (a bounded spec: TorchRL's checks and BenchMARL's squashing read it;
  the env refuses what lies outside, as every front end of the package does);
* ``("agents", "reward")`` (B, N, 1): each vehicle's reward (its running cost of the game,
  negated, less ``collision_penalty`` per step in contact);
* ``done``, ``terminated``, ``truncated`` (B, 1), and the same per vehicle under ``"agents"``
  (B, N, 1): a copy ends for the whole team, at the scenario's length (truncated) or, with
  ``terminate_on_collision``, at a contact.

A reset with ``"_reset"`` (at the root or under ``"agents"``) starts only the flagged copies again.
Seeds: :meth:`set_seed` seeds copy ``i``'s generator with ``seed + i`` at the next reset, as the
vector env's ``reset(seed=seed)`` does; copies restarted later go on with their own generators.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from formation_env._validate import integer, positive
from formation_env.envs.episode import Episodes
from formation_env.envs.options import make_options

from .features import critic_features

#: the group every vehicle is in
GROUP = "agents"


class FormationTorchRLEnv(EnvBase):
    """B copies of a scenario as one TorchRL env (see the module docstring).

    Parameters
    ----------
    scenario : str or Scenario
    num_envs : int
    action_scale : float
        m/s^2 per unit of action.
    device : str
    **options
        :class:`formation_env.EnvOptions` (``collision_penalty``, ``terminate_on_collision``,
        ``k_vehicles``, ...); ``reference_info`` is off (nothing here reads it).
    """

    def __init__(self, scenario, num_envs: int = 1, *, action_scale: float = 1.0, device="cpu", **options) -> None:
        integer("num_envs", num_envs, low=1)
        positive("action_scale", action_scale)
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self._ep = Episodes(scenario, num_envs, make_options({"reference_info": False, **options}))
        self.scenario = self._ep.scenario
        self.action_scale = float(action_scale)
        B, N, m = num_envs, self._ep.core.N, self._ep.core.m
        self._n = N
        self._layout, self._leader = self._ep.core.layout, self.scenario.formation.leader
        state_dim = critic_features(np.zeros((1, self._layout.dim)), self._layout, self._leader).shape[1] - N
        bound = self.scenario.u_max / self.action_scale
        self.observation_spec = Composite(
            {GROUP: Composite(observation=Unbounded((B, N, self._ep.obs_layout.dim), dtype=torch.float32,
                                                    device=device), shape=(B, N)),
             "state": Unbounded((B, state_dim), dtype=torch.float32, device=device)}, shape=(B,))
        self.action_spec = Composite(
            {GROUP: Composite(action=Bounded(-bound, bound, (B, N, m), dtype=torch.float32, device=device),
                              shape=(B, N))}, shape=(B,))
        self.reward_spec = Composite(
            {GROUP: Composite(reward=Unbounded((B, N, 1), dtype=torch.float32, device=device), shape=(B, N))},
            shape=(B,))
        ends = ("done", "terminated", "truncated")
        flags = {k: Categorical(2, (B, 1), dtype=torch.bool, device=device) for k in ends}
        per = {k: Categorical(2, (B, N, 1), dtype=torch.bool, device=device) for k in ends}
        self.done_spec = Composite({**flags, GROUP: Composite(per, shape=(B, N))}, shape=(B,))
        self._seed: int | None = None

    @property
    def group_map(self) -> dict:
        """BenchMARL's group map: one group of every vehicle."""
        return {GROUP: [f"vehicle_{i}" for i in range(self._n)]}

    def _set_seed(self, seed: int | None) -> None:
        self._seed = None if seed is None else int(seed)

    def _observe(self, done: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
                 reward: np.ndarray | None = None) -> TensorDictBase:
        B, N = self.batch_size[0], self._n
        team = critic_features(self._ep.state(), self._layout, self._leader)[::N, :-N]
        out = {GROUP: {"observation": torch.from_numpy(self._ep.local_observations())},
               "state": torch.from_numpy(np.ascontiguousarray(team))}
        for name, flag in (("done", done), ("terminated", terminated), ("truncated", truncated)):
            t = torch.from_numpy(flag.reshape(B, 1))
            out[name] = t
            out[GROUP][name] = t[:, None, :].expand(B, N, 1).clone()
        if reward is not None:
            out[GROUP]["reward"] = torch.from_numpy(reward.astype(np.float32)[..., None])
        out[GROUP] = TensorDict(out[GROUP], batch_size=(B, N), device=self.device)
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        B = self.batch_size[0]
        rows = None
        if tensordict is not None and self._ep.started:
            flags = [tensordict.get(key) for key in ("_reset", (GROUP, "_reset")) if key in tensordict.keys(True)]
            if flags:
                rows = np.flatnonzero(np.any([f.reshape(B, -1).any(-1).cpu().numpy() for f in flags], axis=0))
        seeds = None
        if self._seed is not None:                 # set_seed: every copy from its seed at this reset
            seeds, rows, self._seed = [self._seed + i for i in range(B)], None, None
        self._ep.reset(rows, seeds=seeds)
        no = np.zeros(B, bool)
        return self._observe(no, no, no)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get((GROUP, "action")).detach().cpu().numpy().astype(np.float64)
        reward, terminated, truncated = self._ep.step(self.action_scale * action)
        return self._observe(terminated | truncated, terminated, truncated, reward)

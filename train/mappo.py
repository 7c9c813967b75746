"""MAPPO on stable-baselines3: a shared actor on local observations, a centralised critic on the state.

In ``shared`` mode with ``critic_state`` (:mod:`train.adapters`) every vehicle's observation
is ``[local observation | global state | one-hot index]``. :class:`CentralCriticPolicy` is
SB3's ``ActorCriticPolicy`` with two feature extractors that slice that vector: the actor's
network reads the first ``local_dim`` entries only, the critic's the rest, so the actor stays
decentralised (it can run on a vehicle from what the vehicle observes) while the value
baseline sees the whole team. With ``critic: "local"`` (the default) the same shared mode is
IPPO with parameter sharing. PPO itself is unchanged.
"""

from __future__ import annotations

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, MlpExtractor
from torch import nn


class ObservationSlice(BaseFeaturesExtractor):
    """The entries ``[start, stop)`` of a flat observation."""

    def __init__(self, observation_space: spaces.Box, start: int, stop: int) -> None:
        super().__init__(observation_space, features_dim=stop - start)
        self.start, self.stop = int(start), int(stop)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return observations[:, self.start:self.stop]


class _SplitMlp(nn.Module):
    """SB3's MlpExtractor interface with an actor and a critic of different input sizes."""

    def __init__(self, pi_dim: int, vf_dim: int, net_arch, activation_fn, device) -> None:
        super().__init__()
        arch = net_arch if isinstance(net_arch, dict) else {"pi": list(net_arch), "vf": list(net_arch)}
        actor = MlpExtractor(pi_dim, {"pi": arch["pi"], "vf": []}, activation_fn, device)
        critic = MlpExtractor(vf_dim, {"pi": [], "vf": arch["vf"]}, activation_fn, device)
        self.policy_net, self.value_net = actor.policy_net, critic.value_net
        self.latent_dim_pi, self.latent_dim_vf = actor.latent_dim_pi, critic.latent_dim_vf

    def forward(self, features):
        pi, vf = features
        return self.forward_actor(pi), self.forward_critic(vf)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return self.policy_net(features)

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        return self.value_net(features)


class CentralCriticPolicy(ActorCriticPolicy):
    """MAPPO's policy (see the module docstring); ``local_dim``: the actor's part of an observation."""

    def __init__(self, observation_space, action_space, lr_schedule, *, local_dim: int, **kwargs) -> None:
        n = int(observation_space.shape[0])
        if not 0 < int(local_dim) < n:
            raise ValueError(f"local_dim must be in 1..{n - 1} (the actor's part of a {n}-entry observation), "
                             f"got {local_dim!r}")
        self.local_dim, self._slices = int(local_dim), [(0, int(local_dim)), (int(local_dim), n)]
        kwargs["share_features_extractor"] = False
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def make_features_extractor(self) -> BaseFeaturesExtractor:
        # SB3 makes the actor's extractor first, then the critic's
        start, stop = self._slices.pop(0)
        return ObservationSlice(self.observation_space, start, stop)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = _SplitMlp(self.pi_features_extractor.features_dim,
                                       self.vf_features_extractor.features_dim, self.net_arch,
                                       self.activation_fn, self.device)

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "local_dim": self.local_dim}

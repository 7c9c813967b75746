"""Behaviour cloning from the reference controller, as a warm start for PPO or SAC.

The reference controller's action for every observation is in the infos of the core
(``reference_info=True``); :func:`collect` rolls the reference out through the training env
(so VecNormalize's statistics warm up on the states it visits) and :func:`clone` fits the
policy to it: PPO's Gaussian by maximum likelihood, SAC's actor by least squares on its
deterministic (squashed) action.
"""

from __future__ import annotations

import numpy as np
import torch as th

from formation_env.progress import Progress


def collect(env, samples: int, *, progress: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``samples`` (observation, reference action) pairs from the reference driving ``env``."""
    base = env.unwrapped              # the FormationSB3VecEnv under any SB3 wrappers
    obs = env.reset()
    xs, ys = [], []
    with Progress(samples, "BC: rolling out the reference", enabled=progress) as bar:
        while sum(len(x) for x in xs) < samples:
            act = np.clip(base.reference_actions(), -base.action_bound, base.action_bound)
            xs.append(np.asarray(obs, np.float32))
            ys.append(act)
            obs, *_ = env.step(act)
            bar.update(len(act))
    return np.concatenate(xs)[:samples], np.concatenate(ys)[:samples]


def clone(model, obs: np.ndarray, actions: np.ndarray, *, epochs: int = 10, batch_size: int = 256,
          lr: float = 1e-3, seed: int = 0, progress: bool | None = None) -> list[float]:
    """Fit ``model``'s policy to (obs, actions); returns the mean loss of every epoch."""
    gen = np.random.default_rng(seed)
    policy = model.policy
    sac = hasattr(policy, "actor") and not hasattr(policy, "get_distribution")
    params = policy.actor.parameters() if sac else policy.parameters()
    opt = th.optim.Adam(params, lr=lr)
    x_all = th.as_tensor(obs, device=policy.device)
    if sac:  # SAC's actor squashes into [-1, 1], which SB3 then stretches onto the action box
        actions = np.clip(policy.scale_action(actions), -0.999, 0.999).astype(np.float32)
    y_all = th.as_tensor(actions, device=policy.device)
    losses = []
    policy.set_training_mode(True)
    with Progress(epochs, "BC: fitting the policy", enabled=progress) as bar:
        for _ in range(epochs):
            order = gen.permutation(len(obs))
            total = 0.0
            for start in range(0, len(obs), batch_size):
                idx = th.as_tensor(order[start:start + batch_size], device=policy.device)
                x, y = x_all[idx], y_all[idx]
                if sac:
                    loss = th.mean((policy.actor(x, deterministic=True) - y) ** 2)
                else:
                    loss = -policy.get_distribution(x).log_prob(y).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(idx)
            losses.append(total / len(obs))
            bar.update()
    policy.set_training_mode(False)
    return losses

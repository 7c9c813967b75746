"""Behaviour cloning from the reference controller, as a warm start for PPO or SAC.

The reference controller's action for every observation is in the infos of the core
(``reference_info=True``); :func:`collect` rolls the reference out through the training env
(so VecNormalize's statistics warm up on the states it visits, then are frozen for the
samples) and :func:`clone` fits the policy to it: PPO's Gaussian by maximum likelihood, SAC's
actor by least squares on its deterministic (squashed) action. :func:`dagger` then lets the
cloned learner drive and the online reference label the states it visits. :func:`warm_critic` fits
PPO's value network to the reference's returns, so that the first update does not start from
a critic that knows nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch as th

from formation_env.errors import InvalidArgumentError
from formation_env.progress import Progress


@dataclass(frozen=True)
class Demonstrations:
    """The reference driving the training env: what behaviour cloning and the critic's warm-up fit.

    ``obs`` (S, dim) as the policy sees them (normalised with the frozen statistics; ``raw_obs``
    before normalisation, what DAgger normalises again as the statistics move),
    ``actions`` (S, act_dim) in action units, ``returns`` (S,) the discounted returns-to-go of
    the training reward as the algorithm sees it (VecNormalize-scaled with the frozen statistics),
    and ``complete`` (S,) where that return is whole: its episode ended inside the collection, or
    the steps left weigh less than :data:`TAIL` (``gamma**left < TAIL``). An episode's end is
    taken as its end (no bootstrap at truncation): the reference's cost after it is not counted.
    """

    obs: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    complete: np.ndarray
    raw_obs: np.ndarray


#: a return-to-go is whole when the steps after the collection weigh less than this
TAIL = 0.01


def _roll(env, samples: int, drive, what: str, progress) -> tuple[np.ndarray, ...]:
    """``samples`` steps of ``env`` driven by ``drive(obs, reference_action) -> action``: the raw
    observations, the reference's action at each (the label), raw rewards and dones, time-major."""
    base = env.unwrapped              # the FormationSB3VecEnv under any SB3 wrappers
    norm = _normalizer(env)
    obs = env.reset()
    xs, ys, rs, ds = [], [], [], []
    with Progress(samples, what, enabled=progress) as bar:
        while sum(len(x) for x in xs) < samples:
            label = np.clip(base.reference_actions(), -base.action_bound, base.action_bound)
            xs.append(np.array(norm.get_original_obs() if norm is not None else obs, np.float32))
            ys.append(label)
            obs, rew, done, _ = env.step(drive(obs, label))
            rs.append(np.array(norm.get_original_reward() if norm is not None else rew, np.float64))
            ds.append(np.asarray(done, bool))
            bar.update(len(label))
    return np.array(xs), np.array(ys), np.array(rs), np.array(ds)


def _frozen(env, raw: np.ndarray) -> np.ndarray:
    """Observations as the policy sees them now: normalised with the current statistics, frozen."""
    norm = _normalizer(env)
    return raw if norm is None else np.asarray(norm.normalize_obs(raw), np.float32)


def demonstrate(env, samples: int, *, gamma: float = 0.99, progress: bool | None = None) -> Demonstrations:
    """``samples`` steps of the reference driving ``env`` (see :class:`Demonstrations`).

    Under ``VecNormalize`` the statistics move while the reference drives (they warm up on
    its states); observations and rewards are kept raw and normalised at the end with the
    final, frozen statistics, the ones the policy then starts reinforcement learning with, so
    every sample is seen as the cloned policy will see it.
    """
    xs, ys, rew, done = _roll(env, samples, lambda _obs, label: label, "BC: rolling out the reference", progress)
    norm = _normalizer(env)
    if norm is not None:
        rew = np.asarray(norm.normalize_reward(rew), np.float64)
    ret, ended = np.zeros_like(rew), np.zeros_like(done)
    g, seen = np.zeros(rew.shape[1]), np.zeros(rew.shape[1], bool)
    for t in range(len(rew) - 1, -1, -1):
        g = rew[t] + gamma * np.where(done[t], 0.0, g)
        seen |= done[t]
        ret[t], ended[t] = g, seen
    left = len(rew) - np.arange(len(rew))[:, None]
    complete = ended | (gamma ** left < TAIL)
    raw = xs.reshape(-1, xs.shape[-1])[:samples]
    return Demonstrations(_frozen(env, raw), ys.reshape(-1, ys.shape[-1])[:samples],
                          ret.reshape(-1)[:samples].astype(np.float32), complete.reshape(-1)[:samples], raw)


def learner_states(env, model, samples: int, *, progress: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``samples`` steps of the learner (deterministic) driving ``env``: the raw observations it
    visits and the reference's action at each of them (DAgger's queries)."""
    xs, ys, _, _ = _roll(env, samples, lambda obs, _label: model.predict(obs, deterministic=True)[0],
                         "DAgger: the learner drives, the reference labels", progress)
    return xs.reshape(-1, xs.shape[-1])[:samples], ys.reshape(-1, ys.shape[-1])[:samples]


def dagger(model, env, demos: Demonstrations, rounds: int, samples: int, *, epochs: int = 10, seed: int = 0,
           progress: bool | None = None) -> list[dict]:
    """DAgger (Ross et al., 2011) from a cloned start: ``rounds`` times, the learner drives
    ``env`` for ``samples`` steps, the online reference labels every state it visits, the
    labels join the data set and the policy is fitted again on all of it (normalised with the
    statistics of the moment). Returns per round the learner's mean squared distance to the
    labels on its own states before the refit (its on-policy imitation error) and the data size.
    """
    x_raw, y = demos.raw_obs, demos.actions
    out = []
    for r in range(int(rounds)):
        xs, ys = learner_states(env, model, samples, progress=progress)
        before = float(np.mean((model.predict(_frozen(env, xs), deterministic=True)[0] - ys) ** 2))
        x_raw, y = np.concatenate([x_raw, xs]), np.concatenate([y, ys])
        clone(model, _frozen(env, x_raw), y, epochs=epochs, seed=seed + r + 1, progress=progress)
        out.append({"round": r + 1, "on_policy_error": before, "samples": int(len(y))})
    return out


def collect(env, samples: int, *, progress: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``samples`` (observation, reference action) pairs from the reference driving ``env``
    (:func:`demonstrate`'s observations and actions)."""
    demos = demonstrate(env, samples, progress=progress)
    return demos.obs, demos.actions


def warm_critic(model, demos: Demonstrations, *, epochs: int = 10, batch_size: int = 256, lr: float = 1e-3,
                seed: int = 0, progress: bool | None = None) -> list[float]:
    """Fit a PPO model's value network to the reference's returns-to-go (the whole ones);
    returns the mean squared error of every epoch.

    A cloned actor with an untrained critic gets advantages that are noise at the first
    update, which can undo the cloning; warmed, the critic starts near the value of the
    policy it starts from.
    """
    policy = model.policy
    if not hasattr(policy, "predict_values"):
        raise InvalidArgumentError(f"warm_critic needs an actor-critic policy (PPO), got {type(policy).__name__}")
    idx_ok = np.flatnonzero(demos.complete)
    if idx_ok.size == 0:
        raise InvalidArgumentError("no whole return in the demonstrations: collect more samples per copy "
                                   f"(a return is whole once the steps left weigh < {TAIL})")
    params = list(policy.mlp_extractor.value_net.parameters()) + list(policy.value_net.parameters())

    def loss(x, y):
        return th.mean((policy.predict_values(x).flatten() - y) ** 2)
    return _fit(policy, params, demos.obs[idx_ok], demos.returns[idx_ok], loss, epochs=epochs, batch_size=batch_size,
                lr=lr, seed=seed, what="BC: warming the critic", progress=progress)


def _normalizer(env):
    """The VecNormalize in a stack of SB3 wrappers, or None."""
    from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

    while isinstance(env, VecEnvWrapper):
        if isinstance(env, VecNormalize):
            return env
        env = env.venv
    return None


def clone(model, obs: np.ndarray, actions: np.ndarray, *, epochs: int = 10, batch_size: int = 256,
          lr: float = 1e-3, seed: int = 0, progress: bool | None = None) -> list[float]:
    """Fit ``model``'s policy to (obs, actions); returns the mean loss of every epoch."""
    policy = model.policy
    sac = hasattr(policy, "actor") and not hasattr(policy, "get_distribution")
    params = policy.actor.parameters() if sac else policy.parameters()
    if sac:  # SAC's actor squashes into [-1, 1], which SB3 then stretches onto the action box
        actions = np.clip(policy.scale_action(actions), -0.999, 0.999).astype(np.float32)

    def loss(x, y):
        if sac:
            return th.mean((policy.actor(x, deterministic=True) - y) ** 2)
        return -policy.get_distribution(x).log_prob(y).mean()
    return _fit(policy, params, obs, actions, loss, epochs=epochs, batch_size=batch_size, lr=lr, seed=seed,
                what="BC: fitting the policy", progress=progress)


def _fit(policy, params, x: np.ndarray, y: np.ndarray, loss, *, epochs: int, batch_size: int, lr: float, seed: int,
         what: str, progress) -> list[float]:
    """Adam on ``loss(x, y)`` over shuffled minibatches of ``params``; the mean loss of every epoch."""
    gen = np.random.default_rng(seed)
    opt = th.optim.Adam(params, lr=lr)
    x_all, y_all = th.as_tensor(x, device=policy.device), th.as_tensor(y, device=policy.device)
    losses = []
    policy.set_training_mode(True)
    with Progress(epochs, what, enabled=progress) as bar:
        for _ in range(epochs):
            order = gen.permutation(len(x))
            total = 0.0
            for start in range(0, len(x), batch_size):
                idx = th.as_tensor(order[start:start + batch_size], device=policy.device)
                value = loss(x_all[idx], y_all[idx])
                opt.zero_grad()
                value.backward()
                opt.step()
                total += float(value.detach()) * len(idx)
            losses.append(total / len(x))
            bar.update()
    policy.set_training_mode(False)
    return losses

"""Scoring a model during training on held-out seeds, against the reference on the same seeds."""

from __future__ import annotations

import csv
import os
import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from formation_env import make_policy


def team_episodes(env, act) -> dict:
    """One episode per copy of ``env`` (a FormationSB3VecEnv with ``reset_seeds``).

    ``act(obs) -> actions`` in action units. Returns the mean team return (the players'
    rewards summed: minus the game costs and the collision penalties), the mean summed game
    cost and the share of copies with a contact; in ``deviate`` mode also the deviator's mean
    game cost J_i (``deviator_cost``), what its learner lowers.
    """
    obs = env.reset()
    B, n_per = env.B, env.num_envs // env.B
    ret, cost = np.zeros(B), np.zeros(B)
    contact = np.zeros(B, bool)
    live = np.ones(B, bool)
    own = np.zeros(B)
    while live.any():
        obs, _, done, _ = env.step(act(obs))
        inf, rew = env.step_infos, env.step_rewards          # the true rewards, whatever the training reward
        per_vehicle = inf["cost_formation"] + inf["cost_tracking"] + inf["cost_control"]     # (B, N)
        ret += np.where(live, rew.sum(axis=1), 0.0)
        cost += np.where(live, per_vehicle.sum(axis=1), 0.0)
        if env.mode == "deviate":
            own += np.where(live, per_vehicle[:, env.deviator], 0.0)
        contact |= live & (inf["obstacle_contact"] | inf["vehicle_contact"]).any(axis=1)
        live &= ~done.reshape(B, n_per)[:, 0]
    out = {"team_return": float(ret.mean()), "game_cost": float(cost.mean()),
           "contact_share": float(contact.mean())}
    if env.mode == "deviate":
        out["deviator_cost"] = float(own.mean())
    return out


def reference_actor(env):
    """``act(obs) -> actions`` of ``env`` that make its copies run the reference controller (in
    action units, within the action box; it reads the copies' states, not ``obs``)."""
    ref = make_policy(env.scenario.reference_policy, env.scenario)

    def act(_obs):
        u = ref(env.states()) / env.scale
        return np.clip(u.reshape(env.num_envs, -1), -env.action_bound, env.action_bound).astype(np.float32)
    return act


def reference_score(env) -> dict:
    """:func:`team_episodes` of the reference controller (residual and deviate modes: a zero residual)."""
    if env.residual:
        return team_episodes(env, lambda obs: np.zeros((env.num_envs,) + env.action_space.shape, np.float32))
    return team_episodes(env, reference_actor(env))


class HeldOutEval(BaseCallback):
    """Every ``every`` steps: the model (deterministic) on the held-out copies of ``env``.

    Logs ``eval/team_return``, ``eval/game_cost`` and ``eval/contact_share`` to TensorBoard
    and appends them to ``csv_path`` with the step count and ``wall_seconds``, the data of the
    learning curves. ``wall_seconds`` is the run's wall time at the row, evaluations included,
    summed over resumed sessions: a resume continues from its last kept row's time, so the time
    a killed session spent after that row is not counted.
    """

    def __init__(self, env, every: int, csv_path, normalize=None) -> None:
        super().__init__()
        self.env, self.every, self.csv_path, self.normalize = env, int(every), Path(csv_path), normalize
        self._next = 0
        self._t0, self._offset, self._timed = time.perf_counter(), 0.0, True

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.every + 1) * self.every if self.num_timesteps else 0
        self._t0 = time.perf_counter()
        if self.csv_path.exists():                  # a resume: continue the clock of the rows kept
            with self.csv_path.open(newline="") as fh:
                reader = csv.DictReader(fh)
                rows = list(reader)
            self._timed = "wall_seconds" in (reader.fieldnames or [])   # runs before the column: keep their header
            if self._timed and rows:
                self._offset = float(rows[-1]["wall_seconds"])

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every
            self.record()
        return True

    def record(self) -> dict:
        norm = self.normalize

        def act(obs):
            o = norm.normalize_obs(obs) if norm is not None else obs
            return self.model.predict(o, deterministic=True)[0]
        score = team_episodes(self.env, act)
        for k, v in score.items():
            self.logger.record(f"eval/{k}", v)
        new = not self.csv_path.exists()
        extra = {"wall_seconds": round(self._offset + time.perf_counter() - self._t0, 3)} if self._timed else {}
        with self.csv_path.open("a", newline="") as fh:      # one whole row per write, on disk before going on
            w = csv.writer(fh)
            if new:
                w.writerow(["steps", *score, *extra])
            w.writerow([self.num_timesteps, *score.values(), *extra.values()])
            fh.flush()
            os.fsync(fh.fileno())
        return score

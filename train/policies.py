"""A trained model as a policy of the evaluation suite: ``formation-env evaluate --policies sb3:<zip>``.

The run folder's ``meta.json`` (written by :mod:`train.run`) says the algorithm and the
mode; ``vecnormalize.pkl`` holds the observation statistics. The policy maps the global
state to accelerations like every other policy: in ``shared`` mode it builds each
vehicle's local observation from the state; in ``residual`` mode it adds its correction to
the reference controller's command.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np

from baselines.base import Policy
from formation_env import NashNSBBCPolicy, ObservationLayout, PolicyStep, get_scenario
from formation_env.episode import EnvOptions


class TrainedPolicy(Policy):
    """A stable-baselines3 model of :mod:`train.run` acting on the global state.

    Parameters
    ----------
    scenario : Scenario
    model_path : path to ``model.zip`` (its folder holds ``meta.json``)
    """

    def __init__(self, scenario, model_path) -> None:
        super().__init__(scenario)
        from stable_baselines3 import PPO, SAC

        path = Path(model_path)
        meta_path = path.with_name("meta.json")
        if not path.exists() or not meta_path.exists():
            raise FileNotFoundError(f"{path} (and meta.json next to it) must exist: the output of train.run")
        self.meta = json.loads(meta_path.read_text())
        self.model = {"ppo": PPO, "sac": SAC}[self.meta["algo"]].load(str(path), device="cpu")
        self.mode = self.meta["mode"]
        self._obs_rms, self._clip = None, 10.0
        if self.meta.get("normalize"):
            with path.with_name("vecnormalize.pkl").open("rb") as fh:
                vn = pickle.load(fh)
            self._obs_rms, self._clip, self._eps = vn.obs_rms, vn.clip_obs, vn.epsilon
        opt = EnvOptions()
        self._obs_layout = ObservationLayout(scenario.formation, opt.k_obstacles, opt.sensing_range)
        # a residual corrects the reference it was trained on: that run's avoidance mode, not
        # the evaluated scenario's default (which is "leader" in two thesis scenarios)
        avoid = self.meta.get("reference_avoid") or get_scenario(self.meta["scenario"]).avoid
        self._reference = NashNSBBCPolicy(scenario, avoid=avoid) if self.mode == "residual" else None
        self.observation = self.meta.get("observation", "state")
        want = {"shared": self._obs_layout.dim, "local": self.layout.n * self._obs_layout.dim,
                "state": self.layout.dim}["shared" if self.mode == "shared" else self.observation]
        if self.model.observation_space.shape != (want,):
            raise ValueError(f"{path} was trained on observations of shape {self.model.observation_space.shape}; "
                             f"{scenario.id} gives ({want},)")
        self.avoid = f"sb3-{self.meta['algo']}-{self.mode}"

    def reset(self) -> None:
        if self._reference is not None:
            self._reference.reset()

    def _normalize(self, obs):
        if self._obs_rms is None:
            return obs
        z = (obs - self._obs_rms.mean) / np.sqrt(self._obs_rms.var + self._eps)
        return np.clip(z, -self._clip, self._clip).astype(np.float32)

    def _act(self, states):
        B, N, m = states.shape[0], self.layout.n, self.layout.m
        if self.observation == "state" and self.mode != "shared":
            obs = states.astype(np.float32)
        else:  # local observations, per vehicle (shared) or side by side (joint, residual)
            s = self.layout.unpack(states)
            obs = self._obs_layout.build(s["p"], s["v"], s["p_d"], s["v_d"], s["obs_p"], s["obs_v"], s["obs_r"],
                                         s["obs_present"]).reshape(B * N if self.mode == "shared" else B, -1)
        act, _ = self.model.predict(self._normalize(obs), deterministic=True)
        act = np.clip(np.asarray(act, dtype=float).reshape(B, N, m), -1.0, 1.0)   # the model's action space
        lim = self.scenario.u_max
        if self.mode == "residual":
            nominal = self._reference.act(states).u
            u = np.clip(nominal + self.meta["residual_scale"] * act, -lim, lim)
        else:
            nominal = u = lim * act
        none = np.zeros((B, N), bool)
        return PolicyStep(u=u, u_nash=nominal, nsb_active=none, saturated=np.abs(u).max(axis=-1) >= lim)


def trained_policy_factory(model_path):
    """``(factory, description)`` for the suite: ``factory(scenario, seed) -> TrainedPolicy``."""
    path = Path(model_path)
    meta_path = path.with_name("meta.json")
    if not meta_path.exists():
        raise FileNotFoundError(f"no meta.json next to {path}: pass the model.zip of a train.run folder")
    meta = json.loads(meta_path.read_text())
    desc = f"{meta['algo'].upper()} ({meta['mode']}) trained {meta['steps']} steps on {meta['scenario']}"
    return (lambda sc, seed: TrainedPolicy(sc, path)), desc

"""A trained model as a policy of the evaluation suite: ``formation-env evaluate --policies sb3:<zip>``.

The run folder's ``meta.json`` (written by :mod:`train.run`) says the algorithm and the
mode; ``vecnormalize.pkl`` holds the observation statistics. The policy maps the global
state to accelerations like every other policy: in ``shared`` mode it builds each
vehicle's local observation from the state; in ``residual`` mode it adds its correction to
the reference controller's command; in ``deviate`` mode it adds the deviator's correction to
that vehicle's reference command and leaves the others' commands the reference's.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np

from formation_env import (
    EnvOptions,
    InvalidArgumentError,
    NashNSBBCPolicy,
    ObservationLayout,
    Policy,
    PolicyStep,
    get_scenario,
    list_policies,
    make_policy,
    register_policy,
)

from .features import critic_dim, critic_features, reference_features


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
            raise InvalidArgumentError(f"{path} (and meta.json next to it) must exist: the output of train.run")
        self.meta = json.loads(meta_path.read_text())
        self.model = {"ppo": PPO, "sac": SAC}[self.meta["algo"]].load(str(path), device="cpu")
        self.mode = self.meta["mode"]
        self._residual = self.mode in ("residual", "deviate")
        self._deviator = self.meta.get("deviator")
        self._bound = float(self.model.action_space.high.flat[0])     # its action box, in action units
        self._obs_rms, self._clip = None, 10.0
        if self.meta.get("normalize"):
            with path.with_name("vecnormalize.pkl").open("rb") as fh:
                vn = pickle.load(fh)
            self._obs_rms, self._clip, self._eps = vn.obs_rms, vn.clip_obs, vn.epsilon
        # the observation options it was trained with (runs of earlier releases: the defaults)
        opt = EnvOptions(k_vehicles=self.meta.get("k_vehicles", 0), agent_id=self.meta.get("agent_id", False))
        self._obs_layout = ObservationLayout.from_options(scenario.formation, opt)
        # a residual corrects the reference it was trained on, not the evaluated scenario's
        # default (which is a leader-only mode in two thesis scenarios)
        self._reference = self._trained_reference(scenario) if self._residual else None
        self.observation = self.meta.get("observation", "state")
        want = {"shared": self._obs_layout.dim, "local": self.layout.n * self._obs_layout.dim,
                "state": self.layout.dim}["shared" if self.mode in ("shared", "deviate") else self.observation]
        if self._residual and self.meta.get("sees_reference", False):
            want += (1 if self.mode == "deviate" else self.layout.n) * self.layout.m
        if self.mode == "deviate" and self.observation == "team":
            want += critic_dim(self.layout)
        self._critic_state = self.meta.get("critic", "local") == "state"
        if self._critic_state:                 # MAPPO: the critic's part follows (the actor does not read it)
            want += critic_dim(self.layout)
        if self.model.observation_space.shape != (want,):
            raise ValueError(f"{path} was trained on observations of shape {self.model.observation_space.shape}; "
                             f"{scenario.id} gives ({want},)")
        self.name = f"sb3-{self.meta['algo']}-{self.mode}"
        if self.mode == "deviate":
            if not 0 <= self._deviator < self.layout.n:
                raise InvalidArgumentError(f"{path} deviates vehicle {self._deviator}; {scenario.id} has "
                                           f"{self.layout.n} vehicles")
            self.name += f"-{self._deviator}"

    def _trained_reference(self, scenario) -> Policy:
        spec = self.meta.get("reference")
        if spec in list_policies():
            return make_policy(spec, scenario)
        # runs of release 0.1 recorded the avoidance mode of the Nash + NSB reference only
        avoid = self.meta.get("reference_avoid")
        if avoid is None:
            return make_policy(get_scenario(self.meta["scenario"]).reference_policy, scenario)
        return NashNSBBCPolicy(scenario, avoid=avoid)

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
        i = self._deviator
        if self.observation == "state" and self.mode not in ("shared", "deviate"):
            obs = states.astype(np.float32)
        else:  # local observations, per vehicle (shared), side by side (joint, residual), or the deviator's
            s = self.layout.unpack(states)
            obs = self._obs_layout.build(s["p"], s["v"], s["p_d"], s["v_d"], s["obs_p"], s["obs_v"], s["obs_r"],
                                         s["obs_present"])
            obs = obs[:, i] if self.mode == "deviate" else obs.reshape(B * N if self.mode == "shared" else B, -1)
        lim = self.scenario.u_max
        if self._residual:
            nominal = self._reference.act(states).u
            if self.meta.get("sees_reference", False):       # runs of earlier releases did not
                seen = nominal[:, i:i + 1] if self.mode == "deviate" else nominal
                obs = np.concatenate([obs, reference_features(seen, lim)], axis=1)
            if self.mode == "deviate" and self.observation == "team":
                team = critic_features(states, self.layout, self.scenario.formation.leader)[i::N]
                obs = np.concatenate([obs, team], axis=1)
        if self._critic_state:
            obs = np.concatenate([obs, critic_features(states, self.layout, self.scenario.formation.leader)], axis=1)
        act, _ = self.model.predict(self._normalize(obs), deterministic=True)
        bound = self._bound
        act = np.clip(np.asarray(act, dtype=float), -bound, bound)   # the model's action space
        if self.mode == "deviate":   # the others' corrections are zero, as in training
            full = np.zeros((B, N, m))
            full[:, i] = act.reshape(B, m)
            act = full
        act = act.reshape(B, N, m)
        if self._residual:
            u = np.clip(nominal + self.meta["residual_scale"] * act, -lim, lim)
        else:   # in m/s^2: units of action_scale (runs before it: u_max), at most the actuator bound
            nominal = u = np.clip(self.meta.get("action_scale", lim) * act, -lim, lim)
        none = np.zeros((B, N), bool)
        return PolicyStep(u=u, u_nominal=nominal, safety_active=none, saturated=np.abs(u).max(axis=-1) >= lim)


def _meta(model_path) -> dict:
    meta_path = Path(model_path).with_name("meta.json")
    if not meta_path.exists():
        raise InvalidArgumentError(f"no meta.json next to {model_path}: pass the model.zip of a train.run folder")
    return json.loads(meta_path.read_text())


def describe(model_path) -> str:
    """One line about a trained model (for the evaluation reports)."""
    meta = _meta(model_path)
    return f"{meta['algo'].upper()} ({meta['mode']}) trained {meta['steps']} steps on {meta['scenario']}"


def _trained(scenario, seed, model_path) -> TrainedPolicy:
    return TrainedPolicy(scenario, model_path)


def trained_policy_factory(model_path):
    """``(factory, description)`` for the suite: ``factory(scenario, seed) -> TrainedPolicy``."""
    desc = describe(model_path)
    path = Path(model_path)
    return (lambda sc, seed: TrainedPolicy(sc, path)), desc


def register_policies() -> None:
    """Register ``sb3:<model.zip>`` (entry point ``formation_env.policies``)."""
    register_policy("sb3", _trained, "a stable-baselines3 model of train.run: sb3:<run>/model.zip",
                    takes_argument=True, describe=describe)

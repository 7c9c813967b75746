"""An RLlib model of :mod:`train.rllib_run` as a suite policy: ``formation-env evaluate --policies rllib:<run>/model``.

The shared RLModule acts on every vehicle's local observation, built from the global state
exactly as the PettingZoo env builds it (:class:`formation_env.ObservationLayout` with the
env's default options), and its deterministic action (the Gaussian's mean) is mapped to an
acceleration the way the run's env runners mapped it while training: clipped to the box
``±u_max / action_scale`` and times ``action_scale`` (``meta.json``'s ``"action_mapping":
"clip"``, :mod:`train.rllib_run`), or for runs that recorded no unit, RLlib's
``normalize_actions`` (``[-1, 1]`` stretched onto ``±u_max``, then clipped).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from formation_env import EnvOptions, InvalidArgumentError, ObservationLayout, Policy, PolicyStep, register_policy


def _meta(model_dir) -> dict:
    path = Path(model_dir)
    meta = path.parent / "meta.json"
    if not path.is_dir() or not meta.exists():
        raise InvalidArgumentError(f"{path} must be the model/ folder of a train.rllib_run run (meta.json beside it)")
    data = json.loads(meta.read_text())
    if data.get("library") != "rllib":
        raise InvalidArgumentError(f"{meta} is not an RLlib run's (library {data.get('library')!r})")
    return data


class RLlibPolicy(Policy):
    """The shared module of an RLlib run acting on the global state.

    Parameters
    ----------
    scenario : Scenario
    model_dir : path to the run's ``model/`` (an RLlib checkpoint)
    """

    def __init__(self, scenario, model_dir) -> None:
        super().__init__(scenario)
        import torch
        from ray.rllib.core.rl_module.rl_module import RLModule

        self.meta = _meta(model_dir)
        torch.set_num_threads(1)
        # RLlib reads checkpoints by URI: an absolute path (a relative one has "no scheme")
        path = Path(model_dir).resolve() / "learner_group" / "learner" / "rl_module" / self.meta["module"]
        self.module = RLModule.from_checkpoint(str(path))
        self.module.eval()
        self._torch = torch
        opt = EnvOptions()
        self._obs_layout = ObservationLayout.from_options(scenario.formation, opt)
        shape = getattr(self.module.observation_space, "shape", None)
        if shape != (self._obs_layout.dim,):
            raise InvalidArgumentError(f"{model_dir} was trained on observations of shape {shape}; "
                             f"{scenario.id} gives ({self._obs_layout.dim},)")
        self._dist = self.module.get_inference_action_dist_cls()
        self.name = "rllib-ppo-shared"

    def actions(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic actions, in the module's units (see :meth:`accelerations`), of observations (n, dim)."""
        with self._torch.no_grad():
            out = self.module.forward_inference({"obs": self._torch.from_numpy(np.asarray(obs, np.float32))})
            act = self._dist.from_logits(out["action_dist_inputs"]).to_deterministic().sample()
        return act.numpy().astype(float)

    def accelerations(self, act: np.ndarray) -> np.ndarray:
        """Accelerations [m/s^2] of the module's actions, mapped as the env runners mapped them in training."""
        lim = self.scenario.u_max
        if self.meta.get("action_mapping") == "clip":         # clip_actions to the box, then the unit
            scale = float(self.meta["action_scale"])
            return scale * np.clip(act, -lim / scale, lim / scale)
        # release 0.1's runs, normalize_actions: low + (a + 1) (high - low) / 2 with the box ±u_max, clipped
        return np.clip(lim * act, -lim, lim)

    def _act(self, states):
        B, N, m = states.shape[0], self.layout.n, self.layout.m
        s = self.layout.unpack(states)
        obs = self._obs_layout.build(s["p"], s["v"], s["p_d"], s["v_d"], s["obs_p"], s["obs_v"], s["obs_r"],
                                     s["obs_present"]).reshape(B * N, -1)
        lim = self.scenario.u_max
        u = np.clip(self.accelerations(self.actions(obs)), -lim, lim).reshape(B, N, m)   # the clip: rounding only
        none = np.zeros((B, N), bool)
        return PolicyStep(u=u, u_nominal=u, safety_active=none, saturated=np.abs(u).max(axis=-1) >= lim)


def describe(model_dir) -> str:
    """One line about a trained RLlib model (for the evaluation reports)."""
    meta = _meta(model_dir)
    unit = f", unit {meta['action_scale']:.4g} m/s^2" if meta.get("action_mapping") == "clip" else ""
    return (f"RLlib PPO (one module shared by the vehicles) trained {meta['iteration']} iterations, "
            f"{meta['env_steps']} env steps on {meta['scenario']}{unit}")


def _trained(scenario, seed, model_dir) -> RLlibPolicy:
    try:
        import ray.rllib  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        raise InvalidArgumentError("an rllib: policy needs RLlib and torch: bash scripts/setup.sh train ray") from None
    return RLlibPolicy(scenario, model_dir)


def register_policies() -> None:
    """Register ``rllib:<run>/model`` (entry point ``formation_env.policies``)."""
    register_policy("rllib", _trained, "an RLlib model of train.rllib_run: rllib:<run>/model",
                    takes_argument=True, describe=describe)

"""Train a stable-baselines3 agent on a formation_env scenario.

    python -m train.run --config train/configs/ppo_joint.json [--out runs/ppo_joint]
                        [--total-steps N] [--seed S] [--resume] [--no-progress]

The config (JSON) names the algorithm (``ppo`` or ``sac``), the mode of
:class:`~train.adapters.FormationSB3VecEnv` (``joint``, ``residual``, ``shared``), the
scenario, the number of copies, the step budget, an optional behaviour-cloning warm start
and the algorithm's own arguments; see :class:`TrainConfig`. The run folder gets
``config.json``, TensorBoard logs (``tb/``), checkpoints (``checkpoints/``, with the
VecNormalize statistics and SAC's replay buffer), ``eval.csv`` (held-out seeds, every
``eval_every`` steps, and the reference controller's score on the same seeds in
``reference.json``), and at the end ``model.zip``, ``vecnormalize.pkl`` and ``meta.json``,
which ``formation-env evaluate --policies sb3:<run>/model.zip`` reads. ``--resume``
continues from the last checkpoint with the step counter intact.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import torch as th
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from formation_env.progress import Progress

from . import bc
from .adapters import MODES, FormationSB3VecEnv
from .held_out import HeldOutEval, reference_score

ALGOS = {"ppo": PPO, "sac": SAC}


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Parameters
    ----------
    algo : {"ppo", "sac"}
    mode : {"joint", "residual", "shared"}
    observation : {"local", "state"}
        What a joint or residual policy observes (see :mod:`train.adapters`).
    reward : {"cost", "log_cost"}
        Training reward (see :mod:`train.adapters`); the held-out evaluation scores the game cost.
    scenario : str
    num_envs : int
        Copies of the scenario (``shared``: each gives N samples per step).
    total_steps : int
        SB3 time steps (sub-env transitions: copies, or vehicles in ``shared`` mode).
    seed : int
    eval_seeds : list of int
        Held-out episode seeds (training copies start at ``seed``, far below them).
    eval_every, checkpoint_every : int
        In time steps.
    collision_penalty : float
    residual_scale : float
    normalize : bool
        VecNormalize on observations and rewards.
    bc_samples, bc_epochs : int
        Behaviour-cloning warm start (0 samples: none); not with ``residual``.
    algo_kwargs : dict
        Passed to the SB3 algorithm (``policy_kwargs`` included).
    """

    algo: str = "ppo"
    mode: str = "joint"
    observation: str = "local"
    reward: str = "cost"
    scenario: str = "Formation-RandomObstacles-v0"
    num_envs: int = 16
    total_steps: int = 200_000
    seed: int = 0
    eval_seeds: list = field(default_factory=lambda: list(range(10_000, 10_008)))
    eval_every: int = 20_000
    checkpoint_every: int = 50_000
    collision_penalty: float = 10.0
    residual_scale: float = 2.0
    normalize: bool = True
    bc_samples: int = 0
    bc_epochs: int = 10
    algo_kwargs: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {self.algo!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.bc_samples and self.mode == "residual":
            raise ValueError("behaviour cloning warm-starts joint or shared control; the reference's residual is 0")
        for name in ("num_envs", "total_steps", "eval_every", "checkpoint_every"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be an int >= 1, got {getattr(self, name)!r}")

    @classmethod
    def from_file(cls, path, **overrides) -> TrainConfig:
        data = json.loads(Path(path).read_text())
        data.update({k: v for k, v in overrides.items() if v is not None})
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown config keys {unknown}; known: {sorted(known)}")
        return cls(**data)


class ProgressBar(BaseCallback):
    """formation_env's progress bar over the run's time steps."""

    def __init__(self, total: int, enabled: bool = True) -> None:
        super().__init__()
        self.total, self.enabled, self._bar = total, enabled, None

    def _on_training_start(self) -> None:
        self._bar = Progress(self.total, "training", enabled=self.enabled).__enter__()
        self._bar.update(self.num_timesteps)

    def _on_step(self) -> bool:
        self._bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self._bar.__exit__(None, None, None)


def make_env(cfg: TrainConfig, *, num_envs: int, seed: int, reset_seeds=None, reference_info: bool = False):
    return FormationSB3VecEnv(cfg.scenario, num_envs, mode=cfg.mode, residual_scale=cfg.residual_scale,
                              seed=seed, reset_seeds=reset_seeds, observation=cfg.observation, reward=cfg.reward,
                              collision_penalty=cfg.collision_penalty,
                              reference_info=reference_info or cfg.mode == "residual")


def _latest_checkpoint(folder: Path) -> tuple[Path, int] | None:
    found = [(p, int(m.group(1))) for p in folder.glob("model_*_steps.zip")
             if (m := re.fullmatch(r"model_(\d+)_steps\.zip", p.name))]
    return max(found, key=lambda x: x[1]) if found else None


def train(cfg: TrainConfig, out, *, resume: bool = False, progress: bool = True):
    """Run (or resume) ``cfg`` in folder ``out``; returns the trained model."""
    out = Path(out)
    ckpt_dir = out / "checkpoints"
    th.set_num_threads(1)            # small networks: one thread each, runs side by side on 2 cores
    latest = _latest_checkpoint(ckpt_dir) if resume else None
    if resume and latest is None:
        raise FileNotFoundError(f"--resume: no checkpoint in {ckpt_dir}")
    if not resume and (out / "config.json").exists():
        raise FileExistsError(f"{out} holds a run already; pass --resume or another --out")
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=1) + "\n")
    venv = VecMonitor(make_env(cfg, num_envs=cfg.num_envs, seed=cfg.seed, reference_info=cfg.bc_samples > 0))
    Algo = ALGOS[cfg.algo]
    if latest is not None:
        path, steps = latest
        env = VecNormalize.load(str(ckpt_dir / f"model_vecnormalize_{steps}_steps.pkl"), venv) \
            if cfg.normalize else venv
        model = Algo.load(str(path), env=env, device="cpu")
        buffer = ckpt_dir / f"model_replay_buffer_{steps}_steps.pkl"
        if buffer.exists():
            model.load_replay_buffer(str(buffer))
    else:
        env = VecNormalize(venv, gamma=cfg.algo_kwargs.get("gamma", 0.99)) if cfg.normalize else venv
        model = Algo("MlpPolicy", env, seed=cfg.seed, device="cpu", tensorboard_log=str(out / "tb"),
                     **cfg.algo_kwargs)
        if cfg.bc_samples:
            obs, act = bc.collect(env, cfg.bc_samples, progress=progress)
            losses = bc.clone(model, obs, act, epochs=cfg.bc_epochs, seed=cfg.seed, progress=progress)
            (out / "bc.json").write_text(json.dumps({"samples": cfg.bc_samples, "epoch_losses": losses}) + "\n")
    eval_env = make_env(cfg, num_envs=len(cfg.eval_seeds), seed=0, reset_seeds=cfg.eval_seeds)
    if not (out / "reference.json").exists():
        (out / "reference.json").write_text(json.dumps(reference_score(eval_env)) + "\n")
    n = env.num_envs
    callbacks = CallbackList([
        ProgressBar(cfg.total_steps, progress),
        HeldOutEval(eval_env, cfg.eval_every, out / "eval.csv", env if cfg.normalize else None),
        CheckpointCallback(max(cfg.checkpoint_every // n, 1), str(ckpt_dir), name_prefix="model",
                           save_replay_buffer=cfg.algo == "sac", save_vecnormalize=cfg.normalize),
    ])
    remaining = cfg.total_steps - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=callbacks, reset_num_timesteps=latest is None, tb_log_name="run")
    model.save(str(out / "model.zip"))
    if cfg.normalize:
        env.save(str(out / "vecnormalize.pkl"))
    meta = {"algo": cfg.algo, "mode": cfg.mode, "observation": cfg.observation, "scenario": cfg.scenario,
            "residual_scale": cfg.residual_scale, "normalize": cfg.normalize, "steps": int(model.num_timesteps),
            "reference": getattr(venv.unwrapped.reference, "name", None),
            "reference_avoid": venv.unwrapped.reference_avoid,
            "seed": cfg.seed}
    (out / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    return model


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.run", description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True, help="JSON file of a TrainConfig")
    ap.add_argument("--out", help="run folder (default runs/<config name>)")
    ap.add_argument("--total-steps", type=int)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    cfg = TrainConfig.from_file(args.config, total_steps=args.total_steps, seed=args.seed)
    out = Path(args.out or Path("runs") / Path(args.config).stem)
    try:
        model = train(cfg, out, resume=args.resume, progress=not args.no_progress)
    except (ValueError, FileNotFoundError, FileExistsError) as exc:
        print(f"train.run: error: {exc}", file=sys.stderr)
        return 2
    print(f"trained {model.num_timesteps} steps; wrote {out}/model.zip")
    return 0


if __name__ == "__main__":
    sys.exit(main())

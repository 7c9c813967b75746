"""Train a stable-baselines3 agent on a formation_env scenario.

    python -m train.run --config train/configs/ppo_joint.json [--out runs/ppo_joint]
                        [--total-steps N] [--seed S] [--resume] [--no-progress]

The config (JSON) names the algorithm (``ppo`` or ``sac``), the mode of
:class:`~train.adapters.FormationSB3VecEnv` (``joint``, ``residual``, ``shared``), the
scenario, the number of copies, the step budget, an optional behaviour-cloning warm start
and the algorithm's own arguments; see :class:`TrainConfig`. The run folder gets
``config.json``, TensorBoard logs (``tb/``), checkpoints (``checkpoints/step_<n>/``: the model,
the VecNormalize statistics and SAC's replay buffer, each folder renamed into place once whole,
taken between an update and the next rollout), ``eval.csv`` (held-out seeds, every
``eval_every`` steps, and the reference controller's score on the same seeds in
``reference.json``), and at the end ``model.zip``, ``vecnormalize.pkl`` and ``meta.json``,
which ``formation-env evaluate --policies sb3:<run>/model.zip`` reads. ``--resume``
continues from the newest whole checkpoint with the step counter intact (see :func:`train`);
Ctrl-C saves one and exits with 130.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import torch as th
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

import formation_env as fe
from formation_env._validate import flag, integer, positive, text
from formation_env.control.registry import check_policy_spec
from formation_env.errors import ArgumentTypeError, FormationEnvError, InvalidArgumentError
from formation_env.progress import Progress

from . import action_units, bc, objective, resume_state, schedules
from .adapters import MODES, OBSERVATIONS, RESIDUAL_MODES, REWARDS, FormationSB3VecEnv
from .files import (
    changed_fields,
    config_from_data,
    drop_rows_after,
    read_json_object,
    save_folder,
    whole_folders,
    write_atomic,
)
from .held_out import HeldOutEval, reference_score

ALGOS = {"ppo": PPO, "sac": SAC}
CRITICS = ("local", "state")


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Parameters
    ----------
    algo : {"ppo", "sac"}
    mode : {"joint", "residual", "shared", "deviate"}
    observation : {"local", "state", "team"}
        What a joint or residual policy observes; ``"team"``: a deviator's local observation
        with its copy's state in the team's frame (``deviate`` mode only; see :mod:`train.adapters`).
    desync_starts : bool
        Stagger the training copies: each one's first episode is truncated at a random length
        (:mod:`train.adapters`), so they do not all meet each obstacle at the same time.
    episode_steps : int or None
        Truncate the training episodes after this many steps (the env's ``max_episode_steps``;
        a truncation, so the value is bootstrapped); None: the scenario's length. Where what is
        hard to learn is the start's transient (``Formation-Free-v0``), more of the samples come
        from it; no observation holds the time, so the policy that is best for the discounted
        return is the same. The held-out evaluation always runs whole episodes.
    critic : {"local", "state"}
        ``shared`` PPO's critic: on each vehicle's local observation, as its actor (IPPO with
        parameter sharing), or on the global state and the vehicle's index (MAPPO,
        :mod:`train.mappo`; the actor still sees only its own observation).
    deviator : int or None
        ``deviate`` mode: the vehicle that learns while the others run the reference (an
        exploitability run, :mod:`train.adapters`); None in every other mode.
    reference : str or None
        The policy spec of the reference the env runs (the residual's base, the others' law in
        ``deviate`` mode, the reference row of ``eval.csv``); None: the scenario's. The objective
        check and the priced penalty always use the scenario's.
    k_vehicles, agent_id : int, bool
        Local observations with the nearest other vehicles and a one-hot of the vehicle's
        index (:class:`formation_env.EnvOptions`; off by default).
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
    collision_penalty : float or None
        Subtracted from a vehicle's reward per step in contact; ``None`` (default): priced from
        the reference, so that one contact vehicle-step costs more than its whole episode
        (:func:`train.objective.priced_penalty`).
    check_objective : bool
        Refuse to train unless, under this reward and penalty, the reference beats the
        ``zero`` and ``nash`` floors on the training distribution (:mod:`train.objective`;
        the check is written to ``objective.json`` either way).
    residual_cost : float
        Residual and deviate modes: what the residual's size costs in the training reward,
        ``residual_cost · dt · |δ_i|²`` per vehicle (the game's own form of effort, weight 1 by
        default), so that the learner corrects the reference only where that pays.
    residual_scale : float
        Residual and deviate modes: m/s^2 per unit of the residual action.
    action_scale : {"reference", "effort", "u_max"} or float
        Joint and shared modes: the unit of the action, m/s^2 per unit (:mod:`train.action_units`).
        ``"reference"`` (default): the 99th percentile of the reference's command components
        on the training distribution; ``"effort"``: their effort-weighted median; ``"u_max"``:
        release 0.1's ``[-1, 1]`` box. The resolved number goes to ``meta.json``.
    normalize : bool
        VecNormalize on observations and rewards.
    bc_samples, bc_epochs : int
        Behaviour-cloning warm start (0 samples: none); not with ``residual``. The
        observations are normalised with the statistics frozen after the reference's rollout,
        and PPO's critic is then fitted to the reference's returns (:mod:`train.bc`).
    dagger_rounds : int
        After the cloning, rounds of DAgger (:func:`train.bc.dagger`): the learner drives for
        ``bc_samples`` steps, the online reference labels its states, the policy is refitted on
        everything; needs ``bc_samples``.
    algo_kwargs : dict
        Passed to the SB3 algorithm (``policy_kwargs`` included); ``learning_rate`` and
        ``clip_range`` may be ``"lin_<start>"``, a linear decay to 0 over the run
        (:mod:`train.schedules`).
    """

    algo: str = "ppo"
    mode: str = "joint"
    observation: str = "local"
    critic: str = "local"
    deviator: int | None = None
    reference: str | None = None
    k_vehicles: int = 0
    agent_id: bool = False
    desync_starts: bool = True
    episode_steps: int | None = None
    reward: str = "cost"
    scenario: str = "Formation-RandomObstacles-v0"
    num_envs: int = 16
    total_steps: int = 200_000
    seed: int = 0
    eval_seeds: list = field(default_factory=lambda: list(range(10_000, 10_008)))
    eval_every: int = 20_000
    checkpoint_every: int = 50_000
    collision_penalty: float | None = None
    check_objective: bool = True
    residual_cost: float = 1.0
    residual_scale: float = 2.0
    action_scale: float | str = "reference"
    normalize: bool = True
    bc_samples: int = 0
    bc_epochs: int = 10
    dagger_rounds: int = 0
    algo_kwargs: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, allowed in (("algo", sorted(ALGOS)), ("mode", MODES), ("observation", OBSERVATIONS),
                              ("reward", REWARDS), ("critic", CRITICS)):
            if getattr(self, name) not in allowed:
                raise InvalidArgumentError(f"{name} must be one of {list(allowed)}, got {getattr(self, name)!r}")
        fe.get_scenario(text("scenario", self.scenario))   # an unknown ID fails now, with the closest ones
        for name in ("num_envs", "total_steps", "eval_every", "checkpoint_every", "bc_epochs"):
            integer(name, getattr(self, name), low=1)
        integer("seed", self.seed, low=0)
        integer("bc_samples", self.bc_samples, low=0)
        integer("dagger_rounds", self.dagger_rounds, low=0)
        if self.dagger_rounds and not self.bc_samples:
            raise InvalidArgumentError("dagger_rounds needs bc_samples (the samples of each round) > 0")
        integer("k_vehicles", self.k_vehicles, low=0)
        flag("agent_id", self.agent_id)
        flag("desync_starts", self.desync_starts)
        if self.episode_steps is not None:
            integer("episode_steps", self.episode_steps, low=1)
        if not isinstance(self.eval_seeds, list) or not self.eval_seeds:
            raise ArgumentTypeError(f"eval_seeds must be a non-empty list of ints >= 0, got {self.eval_seeds!r}")
        for k, s in enumerate(self.eval_seeds):
            integer(f"eval_seeds[{k}]", s, low=0)
        if self.collision_penalty is not None:
            positive("collision_penalty", self.collision_penalty, allow_zero=True)
        positive("residual_scale", self.residual_scale)
        if self.critic == "state" and (self.mode != "shared" or self.algo != "ppo"):
            raise InvalidArgumentError(f"critic 'state' (MAPPO) is shared PPO's; got algo {self.algo!r}, "
                                       f"mode {self.mode!r}")
        if (self.observation == "team") != (self.mode == "deviate" and self.observation != "local"):
            raise InvalidArgumentError(f"observation {self.observation!r} in mode {self.mode!r}: deviate mode "
                                       f"observes 'local' or 'team', the others 'local' or 'state'")
        action_units.check_action_scale(self.action_scale)
        if self.deviator is not None or self.mode == "deviate":
            if self.mode != "deviate" or self.deviator is None:
                raise InvalidArgumentError(f"deviator (the vehicle that learns) is mode 'deviate''s, and it needs "
                                           f"one; got deviator {self.deviator!r} in mode {self.mode!r}")
            n = fe.get_scenario(self.scenario).formation.n_vehicles
            integer("deviator", self.deviator, low=0, high=n - 1)
        if self.reference is not None:
            check_policy_spec(text("reference", self.reference))       # an unknown name fails now
        if self.mode in RESIDUAL_MODES and self.action_scale != "reference":
            raise InvalidArgumentError(f"action_scale {self.action_scale!r}: a residual's unit is residual_scale "
                                       f"(leave action_scale out in residual mode)")
        positive("residual_cost", self.residual_cost, allow_zero=True)
        flag("normalize", self.normalize)
        flag("check_objective", self.check_objective)
        if not isinstance(self.algo_kwargs, dict):
            raise ArgumentTypeError(f"algo_kwargs must be a JSON object, got {self.algo_kwargs!r}")
        schedules.check(self.algo_kwargs)
        if self.bc_samples and self.mode in RESIDUAL_MODES:
            raise InvalidArgumentError("behaviour cloning warm-starts joint or shared control; the reference's "
                                       "residual is 0")

    @classmethod
    def from_file(cls, path, **overrides) -> TrainConfig:
        return config_from_data(cls, read_json_object(path), overrides)


class ProgressBar(BaseCallback):
    """formation_env's progress bar over the run's time steps."""

    def __init__(self, total: int, enabled: bool | None = None) -> None:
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


def action_scale(cfg: TrainConfig) -> float | None:
    """The config's action unit in m/s^2 (None in residual and deviate modes, whose unit is ``residual_scale``)."""
    return None if cfg.mode in RESIDUAL_MODES else action_units.resolve(cfg.action_scale, cfg.scenario, cfg.seed)


def make_env(cfg: TrainConfig, *, num_envs: int, seed: int, reset_seeds=None, reference_info: bool = False):
    return FormationSB3VecEnv(cfg.scenario, num_envs, mode=cfg.mode, residual_scale=cfg.residual_scale,
                              action_scale=action_scale(cfg), critic_state=cfg.critic == "state",
                              seed=seed, reset_seeds=reset_seeds, observation=cfg.observation, reward=cfg.reward,
                              collision_penalty=objective.config_penalty(cfg), k_vehicles=cfg.k_vehicles,
                              agent_id=cfg.agent_id, desync_starts=cfg.desync_starts and reset_seeds is None,
                              residual_cost=cfg.residual_cost, deviator=cfg.deviator,
                              reference_info=reference_info or cfg.mode in RESIDUAL_MODES,
                              max_episode_steps=cfg.episode_steps if reset_seeds is None else None,
                              **({} if cfg.reference is None else {"reference": cfg.reference}))


def _save_untrained(model, normalize, folder: Path) -> None:
    """The policy before any update (and VecNormalize's initial statistics): the run's floor.

    ``untrained/model.zip`` evaluates like ``model.zip`` once the run has finished (its
    ``meta.json`` is written then): for a residual run, the residual the learner started from.
    """
    def write(tmp: Path) -> None:
        tmp.mkdir()
        model.save(str(tmp / "model.zip"))
        if normalize is not None:
            normalize.save(str(tmp / "vecnormalize.pkl"))

    # whole or not at all, like a checkpoint (its marker says the step: 0); nothing to prune
    save_folder(folder.parent, folder.name, write, "state.json", {"steps": 0}, prefix=f"{folder.name}_", keep=1)


def checkpoints(folder: Path) -> list[tuple[int, Path]]:
    """Whole checkpoints ``step_<n>/`` (their ``state.json`` is written last), oldest first."""
    return whole_folders(folder, "step_", "state.json")


class RolloutCheckpoint(BaseCallback):
    """Checkpoints every ``every`` steps, taken when a rollout *starts*: after the update on the
    previous one, so a resumed PPO run loses no update (SB3's CheckpointCallback saves mid-rollout,
    before the update, which a resume then never makes).

    Each checkpoint is a folder ``step_<n>/`` (the model, VecNormalize's statistics, SAC's replay
    buffer), written under a temporary name and renamed once whole; the ``keep`` newest stay.
    """

    def __init__(self, folder: Path, every: int, normalize, replay_buffer: bool, keep: int = 2) -> None:
        super().__init__()
        self.folder, self.every, self.norm, self.buffer, self.keep = Path(folder), every, normalize, replay_buffer, keep
        self._next = 0
        self.rollout_start = 0           # the step count at which the current rollout began
        self._start_state: tuple | None = None   # the run state then (PPO's parameters have not moved since)

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.every + 1) * self.every
        self.rollout_start = self.num_timesteps

    def _on_rollout_start(self) -> None:
        self.rollout_start = self.num_timesteps
        if not self.buffer and self.model._last_obs is not None:   # PPO (SAC starts a "rollout" every step)
            self._start_state = resume_state.capture(self.model)
        if self.num_timesteps >= self._next:
            self._next = (self.num_timesteps // self.every + 1) * self.every
            self.save()

    def _on_step(self) -> bool:
        return True

    def save(self, *, at_rollout_start: bool = False) -> Path:
        """A checkpoint now, or (PPO interrupted mid-rollout) as the rollout started."""
        state = self._start_state if at_rollout_start else None
        return save_checkpoint(self.model, self.folder, self.norm, self.buffer, self.keep, state=state)


def save_checkpoint(model, folder: Path, normalize, replay_buffer: bool, keep: int = 2, *,
                    state: tuple | None = None) -> Path:
    """Write ``folder/step_<n>/`` atomically (see :class:`RolloutCheckpoint`); ``state`` is a
    :func:`train.resume_state.capture` to write instead of the run state now."""
    def write(tmp: Path) -> None:
        tmp.mkdir()
        model.save(str(tmp / "model.zip"))
        if replay_buffer:
            model.save_replay_buffer(str(tmp / "replay_buffer.pkl"))
        captured = state if state is not None else (resume_state.capture(model) if model._last_obs is not None
                                                    else None)
        if captured is not None:  # the episodes, random streams and VecNormalize's statistics: an exact resume
            resume_state.write(captured, tmp)
        elif normalize is not None:
            normalize.save(str(tmp / "vecnormalize.pkl"))

    n = int(model.num_timesteps)
    return save_folder(folder, f"step_{n}", write, "state.json", {"steps": n}, prefix="step_", keep=keep)


def _load_newest(ckpt_dir: Path, Algo, venv, cfg):
    """The newest checkpoint that loads whole, falling back to older ones (a torn file is skipped)."""
    errors = []
    for steps, path in reversed(checkpoints(ckpt_dir)):
        try:
            env = VecNormalize.load(str(path / "vecnormalize.pkl"), venv) if cfg.normalize else venv
            model = Algo.load(str(path / "model.zip"), env=env, device="cpu")
            if cfg.algo == "sac":
                if not (path / "replay_buffer.pkl").exists():
                    raise FileNotFoundError("its replay buffer is missing")
                model.load_replay_buffer(str(path / "replay_buffer.pkl"))
            if not resume_state.restore(model, path):
                print(f"train.run: {path.name} holds no run state (an older checkpoint): the resume continues "
                      "on fresh episodes and new random streams", file=sys.stderr)
            return model, env, steps, errors
        except Exception as exc:  # noqa: BLE001 - any damage to one checkpoint: try the one before
            errors.append(f"{path.name}: {type(exc).__name__}: {exc}")
    raise FileNotFoundError(f"no checkpoint in {ckpt_dir} loads: " + "; ".join(errors or ["none there"]))


def train(cfg: TrainConfig, out, *, resume: bool = False, progress: bool | None = None):
    """Run (or resume) ``cfg`` in folder ``out``; returns the trained model.

    ``resume`` continues from the newest whole checkpoint (older ones if it is damaged), with
    the step counter, VecNormalize's statistics and SAC's replay buffer; it refuses a folder
    made with another config (only ``total_steps`` may grow) and leaves a finished run as it
    is. Ctrl-C saves a checkpoint and re-raises ``KeyboardInterrupt``: SAC as it stands, PPO as at the
start of the rollout it was collecting (its parameters have not changed since; the partial
rollout is dropped).
    """
    out = Path(out)
    ckpt_dir = out / "checkpoints"
    th.set_num_threads(1)            # small networks: one thread each, runs side by side on 2 cores
    stored = out / "config.json"
    if resume:
        if not stored.exists():
            raise FileNotFoundError(f"--resume: no checkpoint in {ckpt_dir} ({out} holds no run)")
        changed = changed_fields(json.loads(stored.read_text()), cfg, "total_steps")
        if changed:
            raise ValueError(f"{out} was made with another config ({changed} differ from {stored}); resume "
                             "it with that one (only total_steps may change), or use another --out")
        meta = out / "meta.json"
        if meta.exists() and (out / "model.zip").exists() and json.loads(meta.read_text())["steps"] >= cfg.total_steps:
            return ALGOS[cfg.algo].load(str(out / "model.zip"), device="cpu")      # finished: left as it is
        if not checkpoints(ckpt_dir):  # killed before its first checkpoint: nothing to lose, start over
            print(f"train.run: no checkpoint in {ckpt_dir} yet; starting the run over", file=sys.stderr)
            resume = False
            drop_rows_after(out / "eval.csv", -1)
    elif stored.exists():
        raise FileExistsError(f"{out} holds a run already; pass --resume or another --out")
    aim = objective.check_config(cfg)
    if cfg.check_objective and not aim.passed:
        raise InvalidArgumentError(
            "under this reward a floor beats the reference on the training distribution, so a learner "
            "would be taught to do worse than it:\n" + aim.summary()
            + "\nuse reward 'cost' and collision_penalty null (priced), or set check_objective false")
    venv = VecMonitor(make_env(cfg, num_envs=cfg.num_envs, seed=cfg.seed, reference_info=cfg.bc_samples > 0))
    Algo = ALGOS[cfg.algo]
    if resume:
        model, env, steps, skipped = _load_newest(ckpt_dir, Algo, venv, cfg)
        for why in skipped:
            print(f"train.run: skipped a damaged checkpoint ({why})", file=sys.stderr)
        drop_rows_after(out / "eval.csv", steps)        # the rows a killed run made after it
    else:
        out.mkdir(parents=True, exist_ok=True)
        env = VecNormalize(venv, gamma=cfg.algo_kwargs.get("gamma", 0.99)) if cfg.normalize else venv
        policy, kwargs = "MlpPolicy", schedules.resolve(cfg.algo_kwargs)
        if cfg.critic == "state":   # MAPPO: the critic on the global state, the actor on its own observation
            from .mappo import CentralCriticPolicy
            policy = CentralCriticPolicy
            kwargs["policy_kwargs"] = {**kwargs.get("policy_kwargs", {}), "local_dim": venv.unwrapped.local_dim}
        model = Algo(policy, env, seed=cfg.seed, device="cpu", tensorboard_log=str(out / "tb"), **kwargs)
        _save_untrained(model, env if cfg.normalize else None, out / "untrained")
        if cfg.bc_samples:
            demos = bc.demonstrate(env, cfg.bc_samples, gamma=cfg.algo_kwargs.get("gamma", 0.99), progress=progress)
            losses = bc.clone(model, demos.obs, demos.actions, epochs=cfg.bc_epochs, seed=cfg.seed, progress=progress)
            record = {"samples": cfg.bc_samples, "epoch_losses": losses}
            if cfg.dagger_rounds:
                record["dagger"] = bc.dagger(model, env, demos, cfg.dagger_rounds, cfg.bc_samples,
                                             epochs=cfg.bc_epochs, seed=cfg.seed, progress=progress)
            if cfg.algo == "ppo":
                record["critic_samples"] = int(demos.complete.sum())
                if demos.complete.any():
                    record["critic_losses"] = bc.warm_critic(model, demos, epochs=cfg.bc_epochs, seed=cfg.seed,
                                                             progress=progress)
                else:   # too few steps per copy for one whole return: said, and in bc.json
                    print(f"train.run: the critic is not warmed: {cfg.bc_samples} BC samples hold no whole return "
                          f"(raise bc_samples; see train.bc.Demonstrations)", file=sys.stderr)
            write_atomic(out / "bc.json", json.dumps(record) + "\n")
    # written once the run could start: a start that fails leaves no config.json to block the folder
    write_atomic(stored, json.dumps(dataclasses.asdict(cfg), indent=1) + "\n")
    write_atomic(out / "objective.json", json.dumps(aim.as_dict(), indent=1) + "\n")
    eval_env = make_env(cfg, num_envs=len(cfg.eval_seeds), seed=0, reset_seeds=cfg.eval_seeds)
    if not (out / "reference.json").exists():
        write_atomic(out / "reference.json", json.dumps(reference_score(eval_env)) + "\n")
    norm = env if cfg.normalize else None
    saver = RolloutCheckpoint(ckpt_dir, cfg.checkpoint_every, norm, cfg.algo == "sac")
    callbacks = CallbackList([
        ProgressBar(cfg.total_steps, progress),
        HeldOutEval(eval_env, cfg.eval_every, out / "eval.csv", norm),
        saver,
    ])
    remaining = cfg.total_steps - model.num_timesteps
    if remaining > 0:
        try:
            model.learn(remaining, callback=callbacks, reset_num_timesteps=not resume, tb_log_name="run")
        except KeyboardInterrupt:
            if cfg.algo == "ppo":
                # PPO's parameters are those of the rollout's start: the partial rollout is dropped,
                # and the counter set back so that the resumed run makes whole rollouts as before
                model.num_timesteps = saver.rollout_start
            saver.save(at_rollout_start=cfg.algo == "ppo")
            print(f"train.run: interrupted at {model.num_timesteps} steps; checkpoint saved, "
                  f"--resume continues", file=sys.stderr)
            raise
    save_checkpoint(model, ckpt_dir, norm, cfg.algo == "sac")
    model.save(str(out / "model.zip"))
    if cfg.normalize:
        env.save(str(out / "vecnormalize.pkl"))
    meta = {"algo": cfg.algo, "mode": cfg.mode, "observation": cfg.observation, "scenario": cfg.scenario,
            "residual_scale": cfg.residual_scale, "normalize": cfg.normalize, "steps": int(model.num_timesteps),
            "reference": getattr(venv.unwrapped.reference, "name", None),
            "reference_avoid": venv.unwrapped.reference_avoid,
            "seed": cfg.seed, "k_vehicles": cfg.k_vehicles, "agent_id": cfg.agent_id,
            "sees_reference": cfg.mode in RESIDUAL_MODES, "residual_cost": cfg.residual_cost,
            "action_scale": None if cfg.mode in RESIDUAL_MODES else venv.unwrapped.scale, "critic": cfg.critic,
            "deviator": cfg.deviator}
    write_atomic(out / "meta.json", json.dumps(meta, indent=1) + "\n")
    if (out / "untrained" / "model.zip").exists():   # the same run before its first update
        write_atomic(out / "untrained" / "meta.json", json.dumps({**meta, "steps": 0}, indent=1) + "\n")
    return model


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.run", description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True, help="JSON file of a TrainConfig")
    ap.add_argument("--out", help="run folder (default runs/<config name>)")
    ap.add_argument("--total-steps", type=int)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    ap.add_argument("--no-progress", action="store_true", help="never draw the progress bar")
    ap.add_argument("--progress", action="store_true", help="draw it even off a terminal (default: only on one)")
    args = ap.parse_args(argv)
    out = Path(args.out or Path("runs") / Path(args.config).stem)
    try:
        cfg = TrainConfig.from_file(args.config, total_steps=args.total_steps, seed=args.seed)
        progress = False if args.no_progress else (True if args.progress else None)   # None: on a terminal
        model = train(cfg, out, resume=args.resume, progress=progress)
    except (FormationEnvError, ValueError, FileNotFoundError, FileExistsError) as exc:
        print(f"train.run: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    print(f"trained {model.num_timesteps} steps; wrote {out}/model.zip")
    return 0


if __name__ == "__main__":
    sys.exit(main())

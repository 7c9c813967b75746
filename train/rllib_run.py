"""Multi-agent PPO on RLlib: one policy shared by every vehicle, over the PettingZoo env.

    python -m train.rllib_run --config train/configs/rllib_ppo_shared.json [--out runs/rllib_ppo_shared]
                              [--iterations N] [--seed S] [--num-env-runners K] [--address ADDR]
                              [--resume] [--no-progress]

Every vehicle is an agent of ``formation_env.parallel_env(scenario)`` wrapped by RLlib's
``ParallelPettingZooEnv``, all mapped to one RLModule ``shared`` (parameter sharing: each
vehicle's local observation in, its acceleration out). ``num_env_runners`` is the scale-out
knob: that many env-runner actors sample episodes in parallel, on this machine or across the
Ray cluster at ``--address``. The run folder gets ``config.json``, ``train.csv`` (one row per
iteration: environment steps, mean episode return, wall time), ``checkpoints/iter_<k>/``
(RLlib's own checkpoint, written to a temporary folder and renamed, so a kill leaves the
previous one whole; the two newest are kept), and at the end ``model/`` (the final
checkpoint) and ``meta.json``, which ``formation-env evaluate --policies rllib:<run>/model``
reads. ``--resume`` continues from the newest checkpoint with the iteration counter intact; it
refuses a folder made with another config, and a finished run is left as it is.

Actions are in units of ``action_scale`` m/s^2, as in :mod:`train.run` (:mod:`train.action_units`;
the default ``"reference"``: one unit is the 99th percentile of the reference's command
components): the env runners see the box ``±u_max / action_scale`` (:class:`ScaledActions`),
RLlib clips the Gaussian's samples to it without normalising them (``normalize_actions=False``,
``clip_actions=True``, as SB3's PPO does), and the env gets ``action_scale`` times the action.
``meta.json`` records the unit, and the suite's ``rllib:`` policy acts in it. ``"u_max"`` with
``normalize_actions`` on was release 0.1's mapping (``[-1, 1]`` stretched onto ``±u_max``); runs
without a recorded unit are read that way.

A centralised critic on ``env.state()`` is not built: RLlib's new API stack has no ready
module for it (its examples write a custom RLModule and connector), and the shared
decentralised PPO is the baseline such a critic would be compared with.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from formation_env._validate import integer, positive, text
from formation_env.errors import FormationEnvError, InvalidArgumentError

from . import action_units, objective
from .action_units import ScaledActions
from .files import (
    append_row,
    changed_fields,
    config_from_data,
    drop_rows_after,
    read_json_object,
    save_folder,
    whole_folders,
    write_atomic,
)

ENV_NAME = "formation_env_parallel"   # RLlib's name of the env creator below
MODULE = "shared"


@dataclass(frozen=True)
class RLlibConfig:
    """One RLlib training run (the JSON config of :mod:`train.rllib_run`).

    Parameters
    ----------
    library : "rllib"
        Marks an RLlib config (SB3 configs have no such key).
    scenario : str
    iterations : int
        ``Algorithm.train()`` calls.
    seed : int
    num_env_runners : int
        Env-runner actors sampling in parallel (0: sampling in the driver).
    num_envs_per_env_runner : int
    train_batch_size : int
        Environment steps per iteration (RLlib counts multi-agent batches in env steps; each
        gives one sample per vehicle).
    minibatch_size, num_epochs : int
    lr, gamma : float
    hidden : list of int
        Hidden layer sizes of the policy and value networks.
    action_scale : {"reference", "effort", "u_max"} or float
        The unit of the action, m/s^2 per unit (:mod:`train.action_units`).
    collision_penalty : float or None
        Per vehicle-step in contact; ``None`` (default): priced from the reference
        (:func:`train.objective.priced_penalty`). The run refuses a penalty under which a floor
        beats the reference (:mod:`train.objective`; ``objective.json`` in the run folder).
    checkpoint_every : int
        In iterations (the last one always checkpoints).
    """

    library: str = "rllib"
    scenario: str = "Formation-RandomObstacles-v0"
    iterations: int = 100
    seed: int = 0
    num_env_runners: int = 1
    num_envs_per_env_runner: int = 1
    train_batch_size: int = 8000
    minibatch_size: int = 256
    num_epochs: int = 10
    lr: float = 3e-4
    gamma: float = 0.99
    hidden: list = field(default_factory=lambda: [64, 64])
    action_scale: float | str = "reference"
    collision_penalty: float | None = None
    checkpoint_every: int = 10

    def __post_init__(self) -> None:
        if self.library != "rllib":
            raise InvalidArgumentError(f"library must be 'rllib' in an RLlib config, got {self.library!r}")
        for name in ("iterations", "train_batch_size", "minibatch_size", "num_epochs", "checkpoint_every",
                     "num_envs_per_env_runner"):
            integer(name, getattr(self, name), low=1)
        for name in ("num_env_runners", "seed"):
            integer(name, getattr(self, name), low=0)
        for name in ("lr", "gamma"):
            positive(name, getattr(self, name), allow_zero=True)
        if self.collision_penalty is not None:
            positive("collision_penalty", self.collision_penalty, allow_zero=True)
        if not isinstance(self.hidden, list) or not self.hidden:
            raise InvalidArgumentError(f"hidden must be a non-empty list of ints >= 1, got {self.hidden!r}")
        for k, h in enumerate(self.hidden):
            integer(f"hidden[{k}]", h, low=1)
        action_units.check_action_scale(self.action_scale)
        import formation_env as fe

        fe.get_scenario(text("scenario", self.scenario))     # an unknown ID fails now

    @classmethod
    def from_file(cls, path, **overrides) -> RLlibConfig:
        return config_from_data(cls, read_json_object(path), overrides)


def make_env(env_config: dict):
    """The env RLlib samples from (registered under :data:`ENV_NAME`; runs in each env runner)."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    import formation_env as fe

    env = fe.parallel_env(env_config["scenario"], reference_info=False,
                          collision_penalty=env_config["collision_penalty"])
    return ParallelPettingZooEnv(ScaledActions(env, env_config["action_scale"]))


def action_unit(cfg: RLlibConfig) -> float:
    """The run's action unit in m/s^2 (``cfg.action_scale`` resolved for its scenario and seed)."""
    return action_units.resolve(cfg.action_scale, cfg.scenario, cfg.seed)


def algorithm_config(cfg: RLlibConfig):
    """RLlib's ``PPOConfig`` of a run: one module shared by every vehicle."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.tune.registry import register_env

    register_env(ENV_NAME, make_env)
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"scenario": cfg.scenario, "action_scale": action_unit(cfg),
                                           "collision_penalty": objective.config_penalty(cfg)},
                     normalize_actions=False, clip_actions=True)      # SB3's way: clip to the box, no squash
        .multi_agent(policies={MODULE}, policy_mapping_fn=_shared)
        .env_runners(num_env_runners=cfg.num_env_runners, num_envs_per_env_runner=cfg.num_envs_per_env_runner,
                     num_cpus_per_env_runner=1)
        .learners(num_learners=0)
        .training(train_batch_size_per_learner=cfg.train_batch_size, minibatch_size=cfg.minibatch_size,
                  num_epochs=cfg.num_epochs, lr=cfg.lr, gamma=cfg.gamma)
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(cfg.hidden)))
        .debugging(seed=cfg.seed)
    )


def _shared(agent_id, episode=None, **kwargs) -> str:
    return MODULE


def _checkpoints(folder: Path) -> list[tuple[int, Path]]:
    """Whole checkpoints (``iter_<k>`` with its ``progress.json``), oldest first."""
    return whole_folders(folder, "iter_", "progress.json")


def _save(algo, folder: Path, state: dict) -> Path:
    """Checkpoint atomically (:func:`train.files.save_folder`): RLlib's own checkpoint and ``progress.json``."""
    return save_folder(folder, f"iter_{state['iteration']:06d}", lambda tmp: algo.save_to_path(str(tmp)),
                       "progress.json", state, prefix="iter_")


def _result_numbers(result: dict) -> tuple[int, float]:
    """Environment steps so far and the mean episode return (summed over the vehicles) of an iteration."""
    runners = result.get("env_runners", {})
    steps = runners.get("num_env_steps_sampled_lifetime", result.get("num_env_steps_sampled_lifetime", 0))
    ret = runners.get("episode_return_mean", float("nan"))
    return int(steps or 0), float(ret if ret is not None else float("nan"))


def train(cfg: RLlibConfig, out, *, resume: bool = False, progress: bool = True, address: str | None = None):
    """Run (or resume) ``cfg`` in folder ``out``; returns the run's state (iteration, env steps)."""
    import ray

    out = Path(out).resolve()                 # RLlib's checkpoints take absolute paths only
    config_text = json.dumps(dataclasses.asdict(cfg), indent=1) + "\n"
    if (out / "config.json").exists():
        if not resume:
            raise FileExistsError(f"{out} holds a run already; pass --resume or another --out")
        stored = json.loads((out / "config.json").read_text())
        if "action_scale" not in stored:      # made before action units: its policy acts in release 0.1's
            raise InvalidArgumentError(f"{out} was trained with actions stretched onto ±u_max (a run made before "
                                       "action_scale); it cannot go on in another unit: use another --out")
        changed = changed_fields(stored, cfg, "iterations")
        if changed:
            raise InvalidArgumentError(f"{out} was made with another config ({changed} differ from "
                                       f"{out / 'config.json'}); resume it with that one (only iterations "
                                       "may change), or use another --out")
    elif resume:
        raise FileNotFoundError(f"--resume: {out} holds no run")
    found = _checkpoints(out / "checkpoints")
    if resume and (out / "meta.json").exists():
        return json.loads((out / "meta.json").read_text())       # finished: left as it is
    aim = objective.check_config(cfg)
    if not aim.passed:
        raise InvalidArgumentError("under this collision penalty a floor beats the reference on the training "
                                   "distribution:\n" + aim.summary() + "\nuse collision_penalty null (priced)")
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "objective.json", json.dumps(aim.as_dict(), indent=1) + "\n")
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 **({} if address else {"num_cpus": max(2, cfg.num_env_runners + 1)}))
    try:
        algo = algorithm_config(cfg).build_algo()
        state = {"iteration": 0, "env_steps": 0}
        if resume and found:
            algo.restore_from_path(str(found[-1][1]))
            state = json.loads((found[-1][1] / "progress.json").read_text())
        drop_rows_after(out / "train.csv", state["iteration"])        # rows after it are trained again
        (out / "config.json").write_text(config_text)
        t0, first = time.perf_counter(), state["iteration"]
        while state["iteration"] < cfg.iterations:
            t_it = time.perf_counter()
            steps, ret = _result_numbers(algo.train())
            state = {"iteration": state["iteration"] + 1, "env_steps": steps}
            append_row(out / "train.csv", {"iteration": state["iteration"], "env_steps": steps,
                                            "episode_return_mean": ret,
                                            "seconds": round(time.perf_counter() - t_it, 3)})
            if state["iteration"] % cfg.checkpoint_every == 0 or state["iteration"] == cfg.iterations:
                _save(algo, out / "checkpoints", state)
            if progress:
                done = state["iteration"] - first
                per = (time.perf_counter() - t0) / done
                eta = per * (cfg.iterations - state["iteration"])
                print(f"iteration {state['iteration']}/{cfg.iterations}  env steps {steps}  "
                      f"return {ret:.1f}  {per:.1f} s/it  ETA {eta / 60:.1f} min", file=sys.stderr, flush=True)
        last = _checkpoints(out / "checkpoints")[-1][1]
        model = out / "model"
        tmp = out / ".tmp_model"
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(last, tmp)
        shutil.rmtree(model, ignore_errors=True)
        os.replace(tmp, model)
        meta = {"library": "rllib", "algo": "ppo", "mode": "shared", "module": MODULE, "scenario": cfg.scenario,
                "collision_penalty": cfg.collision_penalty, "seed": cfg.seed, "action_scale": action_unit(cfg),
                "action_mapping": "clip", **state}
        (out / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
        algo.stop()
        return meta
    finally:
        if started:
            ray.shutdown()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.rllib_run", description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True, help="JSON file of an RLlibConfig")
    ap.add_argument("--out", help="run folder (default runs/<config name>)")
    ap.add_argument("--iterations", type=int)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--num-env-runners", type=int)
    ap.add_argument("--address", help="a Ray cluster to run on ('auto': the one this node is part of)")
    ap.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        cfg = RLlibConfig.from_file(args.config, iterations=args.iterations, seed=args.seed,
                                    num_env_runners=args.num_env_runners)
        out = Path(args.out or Path("runs") / Path(args.config).stem)
        meta = train(cfg, out, resume=args.resume, progress=not args.no_progress, address=args.address)
    except (FormationEnvError, ValueError, KeyError, FileNotFoundError, FileExistsError) as exc:
        print(f"train.rllib_run: error: {exc}", file=sys.stderr)
        return 2
    print(f"trained {meta['iteration']} iterations ({meta['env_steps']} env steps); wrote {out}/model")
    return 0


if __name__ == "__main__":
    sys.exit(main())

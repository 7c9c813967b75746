"""BenchMARL's algorithms on formation_env's scenarios, one command (the ``benchmarl`` extra).

    python -m train.benchmarl_run --algorithms mappo ippo --scenarios Formation-Free-v0 [more IDs | all]
                                  [--seeds 0 1 2] [--frames 3000000] [--frames-per-batch 6000]
                                  [--envs 10] [--evaluation-interval 120000] [--out runs/benchmarl]

Every (algorithm, scenario, seed) is one BenchMARL ``Experiment`` on the task of
:mod:`train.benchmarl_task` (parameter sharing in one group, actions in the reference's units,
the game's cost with priced contacts, the team's-frame state for centralised critics), with
BenchMARL's default algorithm and MLP configs (``benchmarl/conf``) and its experiment defaults
except: CPU only, CSV logging (no wandb), no rendering, ``--frames`` frames in all. Each writes
BenchMARL's own folder (its CSV logs, its JSON results for marl-eval, its checkpoints) under
``<out>/<algorithm>-<scenario>-seed<k>/``, next to ``objective.json`` (the check that the reference
beats the floors under the reward). A scenario whose check fails is refused before anything runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from formation_env._validate import integer
from formation_env.errors import FormationEnvError, InvalidArgumentError

from .files import write_atomic

MISSING = "BenchMARL is not installed: `bash scripts/setup.sh benchmarl` (the benchmarl extra)"


def algorithm_config(name: str):
    """BenchMARL's default config of the algorithm ``name`` (one of ``train.benchmarl_task.ALGORITHMS``)."""
    from benchmarl import algorithms

    classes = {"mappo": algorithms.MappoConfig, "ippo": algorithms.IppoConfig, "masac": algorithms.MasacConfig,
               "isac": algorithms.IsacConfig, "maddpg": algorithms.MaddpgConfig, "iddpg": algorithms.IddpgConfig}
    cfg = classes[name].get_from_yaml()
    if hasattr(cfg, "use_tanh_normal"):
        cfg.use_tanh_normal = False        # explore in the action's units, not over ±u_max (train.benchmarl_task)
    return cfg


def experiment_config(frames: int, frames_per_batch: int, envs: int, evaluation_interval: int, folder: Path):
    """BenchMARL's default experiment config with this module's changes (see the module docstring)."""
    from benchmarl.experiment import ExperimentConfig

    cfg = ExperimentConfig.get_from_yaml()
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    cfg.max_n_frames = frames
    cfg.on_policy_collected_frames_per_batch = cfg.off_policy_collected_frames_per_batch = frames_per_batch
    cfg.on_policy_n_envs_per_worker = cfg.off_policy_n_envs_per_worker = envs
    cfg.evaluation = evaluation_interval > 0
    if cfg.evaluation:
        # BenchMARL evaluates every whole number of collection batches
        cfg.evaluation_interval = max(1, evaluation_interval // frames_per_batch) * frames_per_batch
    cfg.loggers, cfg.render, cfg.create_json = ["csv"], False, True
    cfg.save_folder = str(folder)
    return cfg


def run(algorithms, scenarios, seeds, frames: int, frames_per_batch: int, envs: int, evaluation_interval: int,
        out) -> list[Path]:
    """Every (algorithm, scenario, seed) experiment, one after another; returns their folders."""
    from benchmarl.experiment import Experiment
    from benchmarl.models.mlp import MlpConfig

    import formation_env as fe

    from .benchmarl_task import ALGORITHMS, formation_task

    for name in algorithms:
        if name not in ALGORITHMS:
            raise fe.InvalidArgumentError(f"algorithm {name!r}: BenchMARL's continuous-action algorithms are "
                                          f"{list(ALGORITHMS)}")
    integer("frames", frames, low=1)
    integer("frames_per_batch", frames_per_batch, low=1)
    integer("envs", envs, low=1)
    integer("evaluation_interval", evaluation_interval, low=0)
    for seed in seeds:
        integer("seed", seed, low=0)
    ids = fe.list_scenarios() if list(scenarios) == ["all"] else [fe.get_scenario(s).id for s in scenarios]
    # the unit and the price resolved, and the objective checked, on each seed's training copies
    # (as train.run does), every one before anything trains
    tasks = {(sid, seed): formation_task(sid, seed=int(seed)) for sid in ids for seed in seeds}
    folders = []
    for name in algorithms:
        for (sid, seed), task in tasks.items():
            folder = Path(out) / f"{name}-{sid}-seed{seed}"
            folder.mkdir(parents=True, exist_ok=True)
            write_atomic(folder / "objective.json", json.dumps(task.settings.check.as_dict(), indent=1) + "\n")
            Experiment(task=task, algorithm_config=algorithm_config(name), model_config=MlpConfig.get_from_yaml(),
                       critic_model_config=MlpConfig.get_from_yaml(), seed=int(seed),
                       config=experiment_config(frames, frames_per_batch, envs, evaluation_interval, folder)).run()
            folders.append(folder)
    return folders


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.benchmarl_run", description=__doc__.splitlines()[0])
    ap.add_argument("--algorithms", nargs="+", required=True, help="mappo ippo masac isac maddpg iddpg")
    ap.add_argument("--scenarios", nargs="+", required=True, help="scenario IDs, or 'all'")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--frames", type=int, default=3_000_000, help="frames (team steps) per experiment")
    ap.add_argument("--frames-per-batch", type=int, default=6000)
    ap.add_argument("--envs", type=int, default=10, help="copies of the env each collection steps")
    ap.add_argument("--evaluation-interval", type=int, default=120_000, help="frames between evaluations (0: none)")
    ap.add_argument("--out", default="runs/benchmarl")
    args = ap.parse_args(argv)
    try:
        try:
            import benchmarl  # noqa: F401
        except ImportError as exc:
            raise InvalidArgumentError(f"{MISSING} ({exc})") from None
        folders = run(args.algorithms, args.scenarios, args.seeds, args.frames, args.frames_per_batch, args.envs,
                      args.evaluation_interval, args.out)
    except (FormationEnvError, ValueError) as exc:
        print(f"train.benchmarl_run: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    print("wrote " + ", ".join(str(f) for f in folders))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A grid of training seeds × configurations as Ray Tune trials, each a normal run folder.

    python -m train.tune_grid --configs train/configs/ppo_shared.json train/configs/rllib_ppo_shared.json
                              --seeds 0 1 2 --out runs/grid [--address auto] [--cpus-per-trial 1]
                              [--total-steps N] [--iterations N]

Each trial trains one config (an SB3 config of :mod:`train.run`, or an RLlib config of
:mod:`train.rllib_run`: the ``"library": "rllib"`` key tells them apart) with one seed into
``<out>/<config name>-seed<k>/``, the same folder the single-run commands write, so
``formation-env evaluate --policies a=sb3:<out>/ppo_shared-seed0/model.zip ...`` scores it.
Tune places the trials on the cluster's CPUs (``--cpus-per-trial`` each, plus one per env runner
of an RLlib config); its own records go to
``<out>/tune/``. The grid is resumable by running the same command again: a trial whose folder
holds a finished run (``meta.json``) returns at once, one with checkpoints resumes from its
newest, and a folder made with another config is refused.
"""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

from formation_env._validate import integer
from formation_env.errors import FormationEnvError, InvalidArgumentError

from .files import config_from_data, read_json_object


def load_config(path, **overrides):
    """The SB3 :class:`~train.run.TrainConfig` or the :class:`~train.rllib_run.RLlibConfig` in ``path``."""
    data = read_json_object(path)
    if data.get("library") == "rllib":
        from .rllib_run import RLlibConfig

        return config_from_data(RLlibConfig, data, {"seed": overrides.get("seed"),
                                                    "iterations": overrides.get("iterations")})
    from .run import TrainConfig

    return config_from_data(TrainConfig, data, {"seed": overrides.get("seed"),
                                                "total_steps": overrides.get("total_steps")})


def run_folder(out, config_path, seed: int) -> Path:
    """Where the trial of ``config_path`` with ``seed`` trains."""
    return Path(out) / f"{Path(config_path).stem}-seed{seed}"


def trial(params: dict) -> None:
    """One trial (Tune's function trainable): train, or resume, or find finished, one run folder."""
    from ray import tune

    overrides = {k: params.get(k) for k in ("total_steps", "iterations")}
    cfg = load_config(params["config"], seed=params["seed"], **overrides)
    folder = run_folder(params["out"], params["config"], params["seed"])
    finished = (folder / "meta.json").exists()
    if not finished:
        if getattr(cfg, "library", "sb3") == "rllib":
            from .rllib_run import train

            train(cfg, folder, resume=(folder / "config.json").exists(), progress=False)
        else:
            from .run import checkpoints, train

            resume = bool(checkpoints(folder / "checkpoints"))
            if not resume and (folder / "config.json").exists():
                # started, killed before its first checkpoint: nothing to keep
                (folder / "config.json").unlink()
            train(cfg, folder, resume=resume, progress=False)
    tune.report({"finished_before": finished, "folder": str(folder)})


def _resources(cpus: float, params: dict):
    """A trial's CPUs: ``cpus`` for its driver, and one per env runner of an RLlib config.

    Tune puts the env runners an RLlib trial starts into the trial's placement group, so
    they are counted before the trial starts and trials cannot starve each other of CPUs.
    """
    from ray.tune import PlacementGroupFactory

    cfg = load_config(params["config"], seed=params["seed"], total_steps=params.get("total_steps"),
                      iterations=params.get("iterations"))
    runners = cfg.num_env_runners if getattr(cfg, "library", "sb3") == "rllib" else 0
    return PlacementGroupFactory([{"CPU": cpus}] + [{"CPU": 1.0}] * runners)


def run_grid(configs, seeds, out, *, address: str | None = None, cpus_per_trial: float = 1.0,
             total_steps: int | None = None, iterations: int | None = None) -> list[Path]:
    """Run the grid (see the module docstring); returns the run folders, config-major."""
    import ray
    from ray import tune

    out = Path(out).resolve()
    configs = [str(Path(c).resolve()) for c in configs]
    for c in configs:                                       # every config is checked before anything runs
        load_config(c, seed=0, total_steps=total_steps, iterations=iterations)
    if not seeds:
        raise InvalidArgumentError("seeds must be a non-empty list of ints >= 0, got none")
    for k, s in enumerate(seeds):
        integer(f"seeds[{k}]", s, low=0)
    stems = [Path(c).stem for c in configs]
    if len(set(stems)) != len(stems):
        raise ValueError(f"two configs share a name {stems}: their run folders would collide")
    out.mkdir(parents=True, exist_ok=True)
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        space = {"config": tune.grid_search(configs), "seed": tune.grid_search(list(seeds)), "out": str(out),
                 "total_steps": total_steps, "iterations": iterations}
        tuner = tune.Tuner(tune.with_resources(trial, functools.partial(_resources, cpus_per_trial)),
                           param_space=space,
                           run_config=tune.RunConfig(storage_path=str(out / "tune"), name="grid", verbose=1))
        results = tuner.fit()
        errors = [str(r.error) for r in results if r.error is not None]
        if errors:
            raise RuntimeError(f"{len(errors)} trial(s) failed; the first: {errors[0]}")
    finally:
        if started:
            ray.shutdown()
    return [run_folder(out, c, s) for c in configs for s in seeds]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.tune_grid", description=__doc__.splitlines()[0])
    ap.add_argument("--configs", nargs="+", required=True, help="SB3 or RLlib config files")
    ap.add_argument("--seeds", nargs="+", type=int, required=True, help="training seeds")
    ap.add_argument("--out", required=True, help="folder of the grid's run folders")
    ap.add_argument("--address", help="a Ray cluster ('auto': the one this node is part of); default a local Ray")
    ap.add_argument("--cpus-per-trial", type=float, default=1.0)
    ap.add_argument("--total-steps", type=int, help="SB3 configs: override total_steps")
    ap.add_argument("--iterations", type=int, help="RLlib configs: override iterations")
    args = ap.parse_args(argv)
    try:
        folders = run_grid(args.configs, args.seeds, args.out, address=args.address,
                           cpus_per_trial=args.cpus_per_trial, total_steps=args.total_steps,
                           iterations=args.iterations)
    except (FormationEnvError, ValueError, FileNotFoundError, FileExistsError, RuntimeError) as exc:
        print(f"train.tune_grid: error: {exc}", file=sys.stderr)
        return 2
    for f in folders:
        print(f)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What an SB3 checkpoint needs beyond the model for a resume to continue exactly where it stopped.

SB3's ``save`` keeps the parameters, the optimiser and the step counter; a resume from that
alone re-seeds every random stream, resets every episode and restarts VecNormalize's running
returns, so it trains on other data than the uninterrupted run would. This state holds the rest:

* the environments: the batched core of :class:`~train.adapters.FormationSB3VecEnv` (positions,
  velocities, step counters, every copy's random generator and drawn obstacles, the reference
  controller's memory), VecMonitor's running episode sums, VecNormalize's running returns;
* the algorithm's view of them: its last observations and episode-start flags;
* the random streams: torch's, numpy's global one, Python's, the action space's.

With it, a PPO or SAC run resumed from a checkpoint makes the same updates as the uninterrupted
run, bit for bit (``tests/test_train.py``). Checkpoints without it (older runs) still resume,
onto new random streams and fresh episodes.
"""

from __future__ import annotations

import pickle
import random
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

FILE = "run_state.pkl"


def _wrappers(model):
    """The VecNormalize (or None), the VecMonitor and the adapter under ``model``'s env."""
    env, norm, monitor = model.get_env(), None, None
    while hasattr(env, "venv"):
        if isinstance(env, VecNormalize):
            norm = env
        elif isinstance(env, VecMonitor):
            monitor = env
        env = env.venv
    return norm, monitor, env


def capture(model) -> tuple[bytes, bytes | None]:
    """The run state of ``model`` now (see the module docstring), pickled, and VecNormalize's
    statistics as its own ``save`` writes them (None without it): a PPO interrupted mid-rollout
    checkpoints both as its rollout started."""
    norm, monitor, adapter = _wrappers(model)
    state = {
        "adapter": adapter.get_state(),
        "monitor": None if monitor is None else (monitor.episode_returns.copy(), monitor.episode_lengths.copy(),
                                                 monitor.episode_count),
        "returns": None if norm is None else norm.returns.copy(),
        "last_obs": model._last_obs, "last_original_obs": getattr(model, "_last_original_obs", None),
        "last_episode_starts": model._last_episode_starts,
        "torch": th.get_rng_state(), "numpy": np.random.get_state(),  # noqa: NPY002 - SB3 seeds the legacy global stream
        "python": random.getstate(),
        "action_space": model.action_space.np_random,
    }
    return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL), None if norm is None else pickle.dumps(norm)


def write(captured: tuple[bytes, bytes | None], folder: Path) -> None:
    """Write a :func:`capture` into a checkpoint ``folder``: the run state, and VecNormalize's file."""
    state, norm = captured
    folder = Path(folder)
    (folder / FILE).write_bytes(state)
    if norm is not None:
        (folder / "vecnormalize.pkl").write_bytes(norm)


def restore(model, folder: Path) -> bool:
    """Put the run state saved in ``folder`` back into a just-loaded ``model``; False if it has none."""
    path = Path(folder) / FILE
    if not path.exists():
        return False
    with path.open("rb") as fh:
        state = pickle.load(fh)  # noqa: S301 - our own checkpoint, written by save() above
    norm, monitor, adapter = _wrappers(model)
    adapter.set_state(state["adapter"])
    if monitor is not None and state["monitor"] is not None:
        monitor.episode_returns, monitor.episode_lengths, monitor.episode_count = state["monitor"]
    if norm is not None and state["returns"] is not None:
        norm.returns = state["returns"]
    model._last_obs = state["last_obs"]
    model._last_original_obs = state["last_original_obs"]
    model._last_episode_starts = state["last_episode_starts"]
    th.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])  # noqa: NPY002 - the legacy global stream SB3 seeds
    random.setstate(state["python"])
    model.action_space._np_random = state["action_space"]
    return True

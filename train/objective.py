"""The training objective, checked before anything trains on it.

A reward is only worth learning if the behaviour we want scores best under it. On the
config's training distribution (its scenario, unperturbed, episodes seeded like its first
training copies), :func:`check` runs the scenario's reference controller and two floors,
``zero`` (no acceleration) and ``nash`` (the game's command, no avoidance: straight through the
obstacles), each commanding every vehicle directly, and scores them with the config's own
training reward (the same adapter, transform and collision penalty, undiscounted, summed over
the team). The objective is accepted only if the reference's mean return beats both floors'; a
floor that touches nothing may tie it (within :data:`TIE`): where there is nothing to avoid,
the game's command is the reference's (``Formation-Free-v0``).

**Contacts are priced, not shielded.** ``collision_penalty`` is subtracted from a vehicle's
reward for every step it ends in contact. With ``collision_penalty=None`` (the default) it is
:data:`PRICE_FACTOR` times the largest team game cost of one of the reference's episodes on the
check seeds: a single contact vehicle-step then costs more than the reference's whole episode,
so on those episodes no behaviour that touches anything can return more than the reference,
whatever it saves (game costs are never negative). A constraint (Lagrangian PPO, or PPO behind
the CBF shield) would keep the scale of the reward; the price keeps SB3's algorithms unchanged
and states the guarantee in one line. ``reward="log_cost"`` compresses the penalty with the
cost (``-log(1 + c / c0)``) and is refused where the floors win under it.
"""

from __future__ import annotations

import functools
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

import formation_env as fe

#: the training rewards (see :func:`training_reward`)
REWARDS = ("cost", "log_cost")
LOG_COST_SCALE = 0.1  # c0 of reward="log_cost"

#: the policies that must score below the reference
FLOORS = ("zero", "nash")
#: episodes of the check (seeded ``seed, seed + 1, ...`` like the first training copies)
CHECK_EPISODES = 8
#: the priced collision penalty, as a multiple of the reference's largest episode cost
PRICE_FACTOR = 2.0
#: how close (relative) a contact-free floor may come to the reference's return
TIE = 0.01


def training_reward(rewards: np.ndarray, reward: str) -> np.ndarray:
    """The env's per-vehicle rewards (minus the step's cost and penalty) as ``reward`` trains on them.

    ``"cost"``: as they are. ``"log_cost"``: ``-log(1 + c / c0)`` of each step cost ``c = -r``.
    """
    if reward == "log_cost":
        return -np.log1p(-rewards / LOG_COST_SCALE)
    return rewards


@dataclass(frozen=True)
class ObjectiveCheck:
    """What :func:`check` measured: mean team returns under the training reward and more.

    ``returns`` and ``game_costs`` map a policy to its mean over the check's episodes (the
    returns undiscounted, summed over the team; the costs the game's, Σ J_i, without penalty);
    ``contact_steps`` the mean number of vehicle-steps in contact; ``collision_penalty`` the
    penalty used; ``largest_reference_cost`` the reference's largest episode Σ J_i.
    """

    scenario: str
    reward: str
    seeds: tuple
    collision_penalty: float
    reference: str
    returns: dict
    game_costs: dict
    contact_steps: dict
    largest_reference_cost: float

    @property
    def passed(self) -> bool:
        """The reference's return beats every floor's (a contact-free floor may tie it)."""
        ref = self.returns[self.reference]
        return all(ref > self.returns[f] or (self.contact_steps[f] == 0 and ref >= self.returns[f] - TIE * abs(ref))
                   for f in FLOORS)

    def summary(self) -> str:
        """One line per policy: return, Σ J_i and contact vehicle-steps."""
        lines = [f"{self.scenario}, reward {self.reward!r}, collision_penalty {self.collision_penalty:g}, "
                 f"{len(self.seeds)} episodes (seeds {self.seeds[0]}-{self.seeds[-1]}):"]
        for p in (self.reference, *FLOORS):
            lines.append(f"  {p:<14} return {self.returns[p]:>12.5g}   Σ J_i {self.game_costs[p]:>10.4g}   "
                         f"contact vehicle-steps {self.contact_steps[p]:.1f}")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {**asdict(self), "seeds": list(self.seeds), "passed": self.passed}


@functools.lru_cache(maxsize=64)
def _rollout(scenario: str, policy: str, seeds: tuple) -> tuple[np.ndarray, np.ndarray]:
    """One episode per seed of ``policy`` commanding every vehicle: every step's rewards without
    any penalty and contact flags, each (S, n, N), read-only.

    The trajectory does not depend on the penalty or the reward's transform, so every check of a
    scenario scores all of them from this one rollout.
    """
    ep = fe.Episodes(scenario, len(seeds), fe.EnvOptions(collision_penalty=0.0, reference_info=False))
    ep.reset(seeds=list(seeds))
    act = fe.make_policy(policy, ep.scenario)
    act.reset()
    free, touching = [], []
    for _ in range(ep.core.max_episode_steps):
        rewards, _, _ = ep.step(act.act(ep.state()).u)
        free.append(rewards)
        touching.append(ep.infos["obstacle_contact"] | ep.infos["vehicle_contact"])
    out = np.array(free), np.array(touching)
    for x in out:
        x.setflags(write=False)
    return out


def run_policy(scenario: str, policy: str, seeds, *, reward: str, collision_penalty: float):
    """One episode per seed of ``policy`` commanding every vehicle: (returns, Σ J_i, contact steps).

    Returns are the team's undiscounted sums of :func:`training_reward`, what a joint learner's
    episode return is under that reward (:class:`train.adapters.FormationSB3VecEnv`).
    """
    free, touching = _rollout(scenario, policy, tuple(seeds))
    # the env's rewards under this penalty, as it subtracts it (where in contact)
    rewards = np.where(touching, free - collision_penalty, free)
    # summed over the vehicles each step, then step after step (cumsum: in order, as an episode adds up)
    returns = np.cumsum(training_reward(rewards, reward).sum(axis=2), axis=0)[-1]
    costs = -np.cumsum(free.sum(axis=2), axis=0)[-1]
    return returns, costs, touching.sum(axis=(0, 2)).astype(float)


def config_penalty(cfg) -> float:
    """A training config's penalty per contact vehicle-step, :func:`priced_penalty` where it gives none."""
    if cfg.collision_penalty is None:
        return priced_penalty(cfg.scenario, cfg.seed)
    return float(cfg.collision_penalty)


def priced_penalty(scenario: str, seed: int = 0, episodes: int = CHECK_EPISODES) -> float:
    """:data:`PRICE_FACTOR` times the reference's largest episode Σ J_i on the check seeds."""
    sc = fe.get_scenario(scenario)
    seeds = tuple(range(seed, seed + episodes))
    _, costs, _ = run_policy(sc.id, sc.reference_policy, seeds, reward="cost", collision_penalty=0.0)
    return float(PRICE_FACTOR * max(costs.max(), 1.0))


def check(scenario: str, reward: str = "cost", collision_penalty: float | None = None, seed: int = 0,
          episodes: int = CHECK_EPISODES) -> ObjectiveCheck:
    """The reference and the floors under a training reward (see the module docstring)."""
    if reward not in REWARDS:
        raise fe.InvalidArgumentError(f"reward must be one of {REWARDS}, got {reward!r}")
    sc = fe.get_scenario(scenario)
    seeds = tuple(range(seed, seed + episodes))
    penalty = priced_penalty(sc.id, seed, episodes) if collision_penalty is None else float(collision_penalty)
    out = {p: run_policy(sc.id, p, seeds, reward=reward, collision_penalty=penalty)
           for p in (sc.reference_policy, *FLOORS)}
    _, ref_costs, _ = out[sc.reference_policy]
    return ObjectiveCheck(sc.id, reward, seeds, penalty, sc.reference_policy,
                          {p: float(r.mean()) for p, (r, _, _) in out.items()},
                          {p: float(c.mean()) for p, (_, c, _) in out.items()},
                          {p: float(k.mean()) for p, (_, _, k) in out.items()},
                          float(ref_costs.max()))


def check_config(cfg) -> ObjectiveCheck:
    """:func:`check` of a training config's scenario, reward (``"cost"`` if it has none), penalty and seed."""
    return check(cfg.scenario, getattr(cfg, "reward", "cost"), cfg.collision_penalty, cfg.seed)


def table(paths) -> str:
    """A Markdown table of the check of every config file in ``paths`` (``python -m train.objective``)."""
    from .files import read_json_object
    from .rllib_run import RLlibConfig
    from .run import TrainConfig

    out = ["| config | scenario | reward | collision penalty | reference return | `zero` return | `nash` return "
           "| reference Σ J_i | floors' contact vehicle-steps | passes |",
           "|---|---|---|---:|---:|---:|---:|---:|---:|---|"]
    for path in paths:
        data = read_json_object(path)
        cfg = (RLlibConfig if data.get("library") == "rllib" else TrainConfig).from_file(path)
        aim = check_config(cfg)
        r = aim.returns
        out.append(f"| `{Path(path).name}` | {aim.scenario} | {aim.reward} | {aim.collision_penalty:.4g} | "
                   f"{r[aim.reference]:.4g} | {r['zero']:.4g} | {r['nash']:.4g} | "
                   f"{aim.game_costs[aim.reference]:.4g} | "
                   f"{aim.contact_steps['zero']:.1f} / {aim.contact_steps['nash']:.1f} | "
                   f"{'yes' if aim.passed else '**no**'} |")
    return "\n".join(out)


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="The objective check of training configs (train/configs/*.json).")
    ap.add_argument("configs", nargs="*", help="config files (default: every shipped one)")
    args = ap.parse_args(argv)
    paths = args.configs or sorted(str(p) for p in (Path(__file__).parent / "configs").glob("*.json"))
    try:
        print(table(paths))
    except fe.FormationEnvError as exc:
        print(f"train.objective: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Evaluation episodes as functions of names: what every engine maps over a suite's grid.

:func:`episode` takes a policy *spec* (``"nash-nsb-all"``, ``"mine=sb3:run/model.zip"``), a
scenario ID, a seed and a :class:`Perturbation`, all plain picklable values, and builds the
policy inside whichever process runs it (a worker of this machine, a Ray worker on another),
so no policy object ever travels. Its row keeps what the episode *did* (the metrics, the
players' costs: the same on every run of the same platform) apart from how long it *took*
(``row["timing"]``: depends on the machine and its load). :func:`episodes` runs the seeds of one
policy on one scenario as one batch of the core (each row equal to :func:`episode`'s).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import at_most, positive
from ..control.registry import make_policy, parse_policy_spec
from ..envs.simulate import SimulationResult, simulate_batch
from ..errors import ArgumentTypeError, InvalidArgumentError
from ..scenarios import get_scenario
from ..sim.obstacles import Obstacle
from ..sim.scenario import Scenario

#: the key of a row's timing fields (``policy_ms_per_step``, ``episode_seconds``)
TIMING = "timing"
#: largest ranges of a Perturbation [m, m, s]: beyond them it makes another task
PERTURBATION_BOUNDS = {"position": 1.0, "obstacle_shift": 5.0, "appear_shift": 10.0}


@dataclass(frozen=True)
class Perturbation:
    """Ranges of the per-seed perturbation (all uniform, independent).

    Parameters
    ----------
    position : float
        Initial positions: each axis of each vehicle off its slot by up to ± this [m]
        (the scenario's own ``init_noise`` if larger).
    obstacle_shift : float
        Each obstacle's centre moved by up to ± this per axis [m].
    radius_scale : float
        Each obstacle's radius scaled by a factor in ``1 ± radius_scale``.
    speed_scale : float
        Each obstacle's velocity scaled by a factor in ``1 ± speed_scale``.
    appear_shift : float
        Each appearing obstacle's appear time moved by up to ± this [s] (kept ≥ 0.1 s).
    """

    position: float = 0.2
    obstacle_shift: float = 0.5
    radius_scale: float = 0.1
    speed_scale: float = 0.1
    appear_shift: float = 0.5

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, positive(f.name, getattr(self, f.name), allow_zero=True))
        for name in ("radius_scale", "speed_scale"):
            if getattr(self, name) >= 1:
                raise InvalidArgumentError(f"{name} must be < 1 (a factor 1 ± it), got {getattr(self, name)!r}")
        # a perturbation varies a task; beyond these it is another task (and may start in contact)
        for name, bound in PERTURBATION_BOUNDS.items():
            at_most(name, getattr(self, name), bound, "a perturbation, not another task; change the scenario instead")

    def apply(self, scenario: Scenario, seed: int) -> Scenario:
        """``scenario`` perturbed for ``seed`` (its own random parts stay for the episode's seed)."""
        rng = np.random.default_rng([int(seed), 0x5EED])  # a stream apart from the episode's own
        noise = max(scenario.init_noise, self.position)
        start, room = scenario.desired(0.0)[0], scenario.start_room(noise)
        obstacles = []
        for ob in scenario.obstacles:
            m = ob.center.shape[0]
            for _ in range(100):  # one present at the start is drawn again until it clears the team
                appear = ob.appear_time
                if appear > 0:
                    appear = max(0.1, appear + rng.uniform(-self.appear_shift, self.appear_shift))
                moved = Obstacle(ob.center + rng.uniform(-self.obstacle_shift, self.obstacle_shift, m),
                                 ob.radius * rng.uniform(1 - self.radius_scale, 1 + self.radius_scale),
                                 ob.velocity * rng.uniform(1 - self.speed_scale, 1 + self.speed_scale), appear)
                if appear > 0 or np.linalg.norm(start - moved.center, axis=1).min() >= moved.radius + room:
                    break
            else:
                raise InvalidArgumentError(f"the perturbation keeps moving {scenario.id!r}'s obstacle at "
                                           f"{ob.center.tolist()} over the team's start; lower obstacle_shift")
            obstacles.append(moved)
        return dataclasses.replace(scenario, obstacles=tuple(obstacles), init_noise=noise)


def policy_settings(policy) -> str:
    """What a suite row records of the policy that made it: its class and its settings.

    A policy's ``params`` (e.g. :class:`~formation_env.NashNSBParams`) when it has them, else
    its name; two policies with the same text act alike as far as the suite can tell.
    """
    kind = f"{type(policy).__module__}.{type(policy).__qualname__}"
    params = getattr(policy, "params", None)
    return f"{kind}({params!r})" if params is not None else f"{kind}[{getattr(policy, 'name', '')}]"


def result_fields(row: dict) -> dict:
    """A row without its timing: what must be equal wherever and however the episode ran."""
    return {k: v for k, v in row.items() if k not in (TIMING, "policy_ms_per_step")}


def timing(row: dict, key: str = "policy_ms_per_step") -> float:
    """One timing field of a row (rows of release 0.1 kept ``policy_ms_per_step`` at the top)."""
    return row[TIMING][key] if TIMING in row else row[key]


def run_episode(label: str, factory: Callable, scenario_id: str, seed: int, perturbation: Perturbation,
                scenario: Scenario | None = None) -> tuple[dict, SimulationResult]:
    """One episode from a policy factory ``(scenario, seed) -> Policy``: its row and its recorded run.

    ``scenario`` replaces the registry's ``scenario_id`` (for one registered only in the
    calling process); the row still names ``scenario_id``.
    """
    return run_episodes(label, factory, scenario_id, [seed], perturbation, scenario)[0]


def run_episodes(label: str, factory: Callable, scenario_id: str, seeds: Sequence[int], perturbation: Perturbation,
                 scenario: Scenario | None = None) -> list[tuple[dict, SimulationResult]]:
    """The episodes of one policy on one scenario over ``seeds``, as one batch: rows and recorded runs.

    Each seed's policy is built as for one episode. Where every one of them serves a batch
    (:attr:`Policy.batches_rows`) and they are alike (the same :func:`policy_settings`), the
    first acts on all rows at once; else each acts on its own row. Either way every row is
    the one :func:`run_episode` gives for its seed, bit for bit
    (:func:`formation_env.simulate_batch`); ``timing`` is the batch's, shared out per episode.
    """
    t0 = time.perf_counter()
    base = get_scenario(scenario_id) if scenario is None else scenario
    seeds = [int(s) for s in seeds]
    scenarios = [perturbation.apply(base, s) for s in seeds]
    policies = [factory(sc, s) for sc, s in zip(scenarios, seeds, strict=True)]
    settings = [policy_settings(pol) for pol in policies]
    shared = all(getattr(pol, "batches_rows", False) for pol in policies) and len(set(settings)) == 1
    results = simulate_batch(scenarios, policies[0] if shared else policies, seeds)
    seconds = (time.perf_counter() - t0) / len(seeds)
    out = []
    for seed, setting, res in zip(seeds, settings, results, strict=True):
        row = {"policy": label, "scenario": scenario_id, "seed": seed, "policy_settings": setting}
        row.update({k: (v if isinstance(v, int) else float(v)) for k, v in res.metrics.items()})
        row["player_costs"] = [float(x) for x in res.player_costs]
        row["cost_total"] = float(np.sum(res.player_costs))
        row["steps"] = int(len(res.t) - 1)
        row[TIMING] = {"policy_ms_per_step": 1e3 * res.policy_seconds_per_step, "episode_seconds": seconds}
        out.append((row, res))
    return out


def episode(policy: str, scenario_id: str, seed: int, perturbation: Perturbation | None = None, *,
            scenario: Scenario | None = None) -> dict:
    """One evaluation episode, from names only: the row ``formation-env evaluate`` writes.

    Parameters
    ----------
    policy : str
        A spec of the policy registry, ``[label=]name[:argument]`` (see
        :func:`formation_env.list_policies`); the policy is built here, for the perturbed
        scenario and the seed.
    scenario_id : str
        A registered scenario ID.
    seed : int
        The episode's seed: it draws the perturbation and the scenario's random parts.
    perturbation : Perturbation, optional
        The suite's perturbation (default ``Perturbation()``).
    scenario : Scenario, optional
        The scenario itself, for one registered only in the calling process (it then
        travels to the worker instead of its ID being looked up there).

    Returns
    -------
    dict
        ``policy`` (the label), ``scenario``, ``seed``, ``policy_settings``, every metric of
        :mod:`formation_env.sim.metrics`, ``player_costs``, ``cost_total``, ``steps``; and
        apart, ``timing``: ``policy_ms_per_step`` (median wall time of a call) and
        ``episode_seconds``. Everything but ``timing`` is a function of the arguments.
    """
    factory, label, perturbation = _named(policy, [seed], perturbation)
    return run_episode(label, factory, scenario_id, int(seed), perturbation, scenario)[0]


def _named(policy, seeds, perturbation) -> tuple[Callable, str, Perturbation]:
    """The factory and label of a policy spec and the perturbation, each argument checked."""
    if not isinstance(policy, str):
        raise InvalidArgumentError(f"policy must be a spec string like 'nash-nsb-all', got {type(policy).__name__}")
    for seed in seeds:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InvalidArgumentError(f"seed must be an int >= 0, got {seed!r}")
    label, _, _ = parse_policy_spec(policy)
    perturbation = Perturbation() if perturbation is None else perturbation
    if not isinstance(perturbation, Perturbation):
        raise ArgumentTypeError(f"perturbation must be a Perturbation or None, got {type(perturbation).__name__}")

    def factory(sc, s):
        return make_policy(policy, sc, s)

    return factory, label, perturbation


def episodes(policy: str, scenario_id: str, seeds: Sequence[int], perturbation: Perturbation | None = None, *,
             scenario: Scenario | None = None) -> list[dict]:
    """The rows of :func:`episode` for each of ``seeds``, run as one batch (:func:`run_episodes`).

    Arguments as :func:`episode`'s, with a sequence of seeds; the rows come in their order and
    equal :func:`episode`'s in everything but ``timing``.
    """
    if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__iter__"):
        raise InvalidArgumentError(f"seeds must be a sequence of ints >= 0, got {seeds!r}")
    seeds = list(seeds)
    if not seeds:
        raise InvalidArgumentError("seeds is empty: give at least one seed")
    factory, label, perturbation = _named(policy, seeds, perturbation)
    return [row for row, _ in run_episodes(label, factory, scenario_id, seeds, perturbation, scenario)]

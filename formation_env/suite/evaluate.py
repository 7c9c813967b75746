"""The evaluation suite: every policy on every scenario over K seeds, the same metrics for all.

An episode is ``(policy, scenario, seed)``. The seed perturbs the scenario within the ranges
of :class:`Perturbation` (and draws its random parts, e.g. the obstacles of
``Formation-RandomObstacles-v0``), so a result is a distribution over seeds. Every policy
sees the same perturbed scenario for a given seed.

Output in ``out/``:

* ``episodes.jsonl``: one JSON object per episode, appended and flushed as soon as it is
  done (an interrupted run resumes where it stopped; a torn last line is dropped): the
  metrics of :mod:`formation_env.sim.metrics`, each player's game cost ``player_costs`` (J_i)
  and their sum ``cost_total``, ``policy_ms_per_step`` (median wall time of one policy
  call) and ``policy_settings`` (the policy's class and settings, :func:`policy_settings`).
  ``Infinity`` stands for "never" (recovery) and "nothing there" (clearances). A resumed run
  refuses a folder whose rows were made by a policy of the same label with other settings.
* ``suite.json``: the perturbation ranges; a resumed run must use the same.
* ``summary.md``: means with 95% confidence intervals (Student t) per scenario and policy,
  and over all scenarios; the wall times in a separate table (they depend on the machine).
* ``figures/<scenario>.png``: the policies side by side on the first seed;
  ``figures/summary.png``: one point per policy.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validate import positive
from ..control.registry import describe_policy, make_policy, parse_policy_spec
from ..envs.simulate import SimulationResult, simulate
from ..errors import InvalidArgumentError
from ..progress import Progress
from ..scenarios import get_scenario
from ..sim.obstacles import Obstacle
from ..sim.scenario import Scenario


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
            positive(f.name, getattr(self, f.name), allow_zero=True)
        for name in ("radius_scale", "speed_scale"):
            if getattr(self, name) >= 1:
                raise InvalidArgumentError(f"{name} must be < 1 (a factor 1 ± it), got {getattr(self, name)!r}")

    def apply(self, scenario: Scenario, seed: int) -> Scenario:
        """``scenario`` perturbed for ``seed`` (its own random parts stay for the episode's seed)."""
        rng = np.random.default_rng([int(seed), 0x5EED])  # a stream apart from the episode's own
        obstacles = []
        for ob in scenario.obstacles:
            m = ob.center.shape[0]
            appear = ob.appear_time
            if appear > 0:
                appear = max(0.1, appear + rng.uniform(-self.appear_shift, self.appear_shift))
            obstacles.append(Obstacle(
                ob.center + rng.uniform(-self.obstacle_shift, self.obstacle_shift, m),
                ob.radius * rng.uniform(1 - self.radius_scale, 1 + self.radius_scale),
                ob.velocity * rng.uniform(1 - self.speed_scale, 1 + self.speed_scale),
                appear))
        return dataclasses.replace(scenario, obstacles=tuple(obstacles),
                                   init_noise=max(scenario.init_noise, self.position))


def policy_settings(policy) -> str:
    """What a suite row records of the policy that made it: its class and its settings.

    A policy's ``params`` (e.g. :class:`~formation_env.NashNSBParams`) when it has them, else
    its name; two policies with the same text act alike as far as the suite can tell.
    """
    kind = f"{type(policy).__module__}.{type(policy).__qualname__}"
    params = getattr(policy, "params", None)
    return f"{kind}({params!r})" if params is not None else f"{kind}[{getattr(policy, 'name', '')}]"


def _row(policy: str, scenario: str, seed: int, res: SimulationResult, settings: str) -> dict:
    row = {"policy": policy, "scenario": scenario, "seed": int(seed), "policy_settings": settings}
    row.update({k: (v if isinstance(v, int) else float(v)) for k, v in res.metrics.items()})
    row["player_costs"] = [float(x) for x in res.player_costs]
    row["cost_total"] = float(np.sum(res.player_costs))
    row["policy_ms_per_step"] = 1e3 * res.policy_seconds_per_step
    row["steps"] = int(len(res.t) - 1)
    return row


def run_episode(name: str, factory: Callable, scenario_id: str, seed: int,
                perturbation: Perturbation) -> tuple[dict, SimulationResult]:
    """One episode: the JSONL row and the recorded run."""
    sc = perturbation.apply(get_scenario(scenario_id), seed)
    policy = factory(sc, seed)
    res = simulate(sc, policy, seed=int(seed))
    return _row(name, scenario_id, seed, res, policy_settings(policy)), res


def read_rows(path) -> list[dict]:
    """The rows of an ``episodes.jsonl``; a torn (half-written) last line is dropped."""
    path = Path(path)
    if not path.exists():
        return []
    rows = []
    lines = path.read_text().splitlines()
    for n, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if n == len(lines) - 1:  # interrupted while writing it
                break
            raise InvalidArgumentError(f"{path}: line {n + 1} is not JSON") from None
    return rows


def _check_manifest(out: Path, perturbation: Perturbation) -> None:
    path = out / "suite.json"
    want = {"perturbation": dataclasses.asdict(perturbation)}
    if path.exists():
        have = json.loads(path.read_text())
        if have != want:
            raise InvalidArgumentError(
                f"{out} holds episodes of another suite ({have}); this run asks for {want}. "
                "Use another --out or the same perturbation.")
    else:
        path.write_text(json.dumps(want, indent=1) + "\n")


def resolve_policies(specs: Sequence[str]) -> tuple[dict, dict]:
    """Factories ``(scenario, seed) -> policy`` and descriptions of policy specs, by label.

    Specs are ``[label=]name[:argument]`` of the policy registry
    (:func:`formation_env.list_policies`); unknown names and repeated labels are refused
    before anything runs.
    """
    factories, descriptions = {}, {}
    for spec in specs:
        label, _, _ = parse_policy_spec(spec)
        if label in factories:
            raise InvalidArgumentError(f"policy {label!r} is named twice")
        descriptions[label] = describe_policy(spec)            # an unknown name fails here
        factories[label] = functools.partial(make_policy, spec)
    return factories, descriptions


def evaluate(policies: Sequence[str] | Mapping[str, Callable], scenarios: Sequence[str], seeds: Sequence[int], out, *,
             perturbation: Perturbation | None = None, figures: bool = True, progress: bool = True,
             descriptions: Mapping[str, str] | None = None) -> list[dict]:
    """Run (or resume) a suite and write its outputs (see the module docstring).

    Parameters
    ----------
    policies : sequence of policy specs, or mapping of name -> factory ``(scenario, seed) -> policy``
        Specs of the policy registry (``["nash-nsb-all", "zero", "mine=sb3:run/model.zip"]``).
    scenarios : registered scenario IDs
    seeds : episode seeds
    out : directory
    perturbation : Perturbation, optional
    figures : bool
        Draw the comparison figures (one re-run per policy and scenario on the first seed).
    progress : bool
        Show a progress bar on stderr.
    descriptions : mapping of name -> str, optional
        One line per policy for the summary.

    Returns
    -------
    list of dict
        The rows of the suite's episodes, in suite order.
    """
    if not policies:
        raise InvalidArgumentError("no policies to evaluate")
    if not isinstance(policies, Mapping):
        policies, described = resolve_policies(list(policies))
        descriptions = {**described, **(descriptions or {})}
    if not scenarios or not seeds:
        raise InvalidArgumentError("no scenarios or no seeds to evaluate")
    for sid in scenarios:
        get_scenario(sid)  # unknown IDs fail now, with "did you mean", not halfway through
    perturbation = Perturbation() if perturbation is None else perturbation
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _check_manifest(out, perturbation)
    path = out / "episodes.jsonl"
    done = {(r["policy"], r["scenario"], r["seed"]): r for r in read_rows(path)}
    _rewrite_if_torn(path, list(done.values()))
    _check_settings(policies, done, perturbation, path)
    todo = [(p, s, int(k)) for s in scenarios for p in policies for k in seeds if (p, s, int(k)) not in done]
    with Progress(len(todo), "evaluating", enabled=progress) as bar, path.open("a") as fh:
        for name, sid, seed in todo:
            row, _ = run_episode(name, policies[name], sid, seed, perturbation)
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
            done[(name, sid, seed)] = row
            bar.update()
    rows = [done[(p, s, int(k))] for s in scenarios for p in policies for k in seeds]
    (out / "summary.md").write_text(summarize(rows, descriptions))
    if figures:
        _figures(policies, scenarios, int(seeds[0]), perturbation, rows, out / "figures", progress)
    return rows


def _check_settings(policies: Mapping[str, Callable], done: dict, perturbation: Perturbation, path: Path) -> None:
    """Refuse to resume where a label's rows were made by a policy with other settings.

    Each label's policy is built once, for the scenario and seed of one of its rows, and its
    :func:`policy_settings` compared with that row's (rows of older suites carry none: taken
    as they are).
    """
    for name, factory in policies.items():
        row = next((r for (p, _, _), r in done.items() if p == name and "policy_settings" in r), None)
        if row is None:
            continue
        sc = perturbation.apply(get_scenario(row["scenario"]), row["seed"])
        now = policy_settings(factory(sc, row["seed"]))
        if now != row["policy_settings"]:
            raise InvalidArgumentError(
                f"{path} holds episodes of {name!r} made with other settings:\n  then: {row['policy_settings']}\n"
                f"  now:  {now}\nUse another --out, another label, or remove that policy's rows.")


def _rewrite_if_torn(path: Path, rows: list[dict]) -> None:
    """Drop a torn last line so that appending starts on a fresh line."""
    if path.exists() and path.stat().st_size and not path.read_bytes().endswith(b"\n"):
        path.write_text("".join(json.dumps(r) + "\n" for r in rows))


# ------------------------------------------------------------------ summary
def ci95(values) -> tuple[float, float]:
    """Mean and half width of its 95% confidence interval (Student t; nan width for one value)."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return math.nan, math.nan
    mean = float(x.mean())
    if x.size < 2:
        return mean, math.nan
    half = float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return mean, half


def _pm(values) -> str:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return "–"
    mean, half = ci95(finite)
    tail = "" if math.isnan(half) else f" ± {half:.2g}"
    note = "" if len(finite) == len(values) else f" ({len(finite)}/{len(values)})"
    return f"{mean:.3g}{tail}{note}"


#: summary columns: (header, how to get it from a group of rows)
SUMMARY_COLUMNS: tuple[tuple[str, Callable], ...] = (
    ("episodes", lambda g: str(len(g))),
    ("contact-free", lambda g: _free_share(g)),
    ("obstacle contacts", lambda g: _pm([r["obstacle_collisions"] for r in g])),
    ("vehicle contacts", lambda g: _pm([r["vehicle_collisions"] for r in g])),
    ("min obstacle clearance [m]", lambda g: _pm([r["min_obstacle_clearance"] for r in g])),
    ("formation RMS [m]", lambda g: _pm([r["formation_error_rms"] for r in g])),
    ("tracking RMS [m]", lambda g: _pm([r["tracking_error_rms"] for r in g])),
    ("final formation [m]", lambda g: _pm([r["formation_error_final"] for r in g])),
    ("recovery [s]", lambda g: _pm([r["recovery_time"] for r in g])),
    ("Σ J_i", lambda g: _pm([r["cost_total"] for r in g])),
    ("max jump [m/s²]", lambda g: _pm([r["max_command_jump"] for r in g if "max_command_jump" in r])),
    ("reactivations", lambda g: _pm([r["reactivations"] for r in g if "reactivations" in r])),
)


def _contact_free(row: dict) -> bool:
    return row["obstacle_collisions"] == 0 and row["vehicle_collisions"] == 0


def _free_share(group: list) -> str:
    return f"{100 * np.mean([_contact_free(r) for r in group]):.0f}%"


def _table(groups: dict, first: str) -> list[str]:
    heads = [first] + [h for h, _ in SUMMARY_COLUMNS]
    lines = ["| " + " | ".join(heads) + " |", "|---|" + "---:|" * len(SUMMARY_COLUMNS)]
    for key, g in groups.items():
        lines.append(f"| {key} | " + " | ".join(fn(g) for _, fn in SUMMARY_COLUMNS) + " |")
    return lines


def _matrix(groups: Mapping[tuple, list], policies: list, scenarios: list) -> list[str]:
    """Scenarios by policies, each cell ``contact-free share · Σ J_i`` (mean ± CI half width)."""
    lines = ["| scenario | " + " | ".join(policies) + " |", "|---|" + "---:|" * len(policies)]
    for sid in scenarios:
        cells = []
        for p in policies:
            g = groups.get((p, sid), [])
            cells.append(f"{_free_share(g) if g else '–'} · {_pm([r['cost_total'] for r in g])}")
        lines.append(f"| {sid} | " + " | ".join(cells) + " |")
    return lines


def summarize(rows: Sequence[dict], descriptions: Mapping[str, str] | None = None) -> str:
    """The Markdown summary of a suite's rows (deterministic: wall times are a table apart)."""
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    seeds = sorted({r["seed"] for r in rows})
    lines = [f"# Evaluation summary\n\n{len(rows)} episodes: {len(policies)} policies × {len(scenarios)} "
             f"scenarios × {len(seeds)} seeds. Mean ± half width of the 95% confidence interval over "
             "seeds; `(k/n)`: the mean is over the k episodes where the value is finite (recovery: "
             "episodes that recovered; clearance: episodes with an obstacle). Σ J_i: the players' game "
             "costs summed (lower is better).\n"]
    if descriptions:
        lines += ["| policy | what it is |", "|---|---|"]
        lines += [f"| {p} | {descriptions.get(p, '')} |" for p in policies]
        lines.append("")
    lines += ["## Over all scenarios\n"]
    lines += _table({p: [r for r in rows if r["policy"] == p] for p in policies}, "policy")
    groups: dict[tuple, list] = {}                       # (policy, scenario) -> rows, grouped once
    for r in rows:
        groups.setdefault((r["policy"], r["scenario"]), []).append(r)
    lines += ["\n## Per scenario: contact-free share · Σ J_i\n"]
    lines += _matrix(groups, policies, scenarios)
    for sid in scenarios:
        lines += [f"\n## {sid}\n"]
        lines += _table({p: groups.get((p, sid), []) for p in policies}, "policy")
    lines += ["\n## Wall time per policy call (this machine; not part of the comparison)\n",
              "| policy | median [ms] | 90th percentile [ms] |", "|---|---:|---:|"]
    for p in policies:
        t = [r["policy_ms_per_step"] for r in rows if r["policy"] == p]
        lines.append(f"| {p} | {np.median(t):.3f} | {np.percentile(t, 90):.3f} |")
    return "\n".join(lines) + "\n"


def summary_points(rows: Sequence[dict]) -> dict:
    """Per policy: mean formation RMS and min clearance with CI half widths, and contact share."""
    pts = {}
    for p in dict.fromkeys(r["policy"] for r in rows):
        g = [r for r in rows if r["policy"] == p]
        fx, dfx = ci95([r["formation_error_rms"] for r in g])
        cl = [r["min_obstacle_clearance"] for r in g if math.isfinite(r["min_obstacle_clearance"])]
        cy, dcy = ci95(cl) if cl else (math.nan, math.nan)
        share = 1.0 - float(np.mean([_contact_free(r) for r in g]))
        pts[p] = (fx, 0.0 if math.isnan(dfx) else dfx, cy, 0.0 if math.isnan(dcy) else dcy, share)
    return pts


def _figures(policies, scenarios, seed, perturbation, rows, folder: Path, progress: bool) -> None:
    from . import figures as plotting  # lazy: matplotlib only when figures are drawn

    folder.mkdir(parents=True, exist_ok=True)
    with Progress(len(scenarios) * len(policies), "figures", enabled=progress) as bar:
        for sid in scenarios:
            runs = {}
            for name, factory in policies.items():
                runs[name] = run_episode(name, factory, sid, seed, perturbation)[1]
                bar.update()
            plotting.compare(runs, folder / f"{sid}.png")
    plotting.summary_scatter(summary_points(rows), folder / "summary.png")

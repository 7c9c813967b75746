"""The evaluation suite: every policy on every scenario over K seeds, the same metrics for all.

An episode is ``(policy, scenario, seed)``. The seed perturbs the scenario within the ranges
of :class:`Perturbation` (and draws its random parts, e.g. the obstacles of
``Formation-RandomObstacles-v0``), so a result is a distribution over seeds. Every policy
sees the same perturbed scenario for a given seed.

Output in ``out/``:

* ``episodes.jsonl``: one JSON object per episode, appended and flushed as soon as it is
  done (an interrupted run resumes where it stopped; a torn last line is dropped): the
  metrics of :mod:`formation_env.sim.metrics`, each player's game cost ``player_costs`` (J_i)
  and their sum ``cost_total``, ``policy_settings`` (the policy's class and settings,
  :func:`policy_settings`), and apart from these results ``timing`` (``policy_ms_per_step``,
  the median wall time of one policy call per episode, and ``episode_seconds``, the task's
  wall time per episode: a task's seeds run as one batch). A row is
  :func:`formation_env.suite.episode.episode` of its policy spec, scenario and seed; rows come
  in the order an engine (:mod:`formation_env.suite.engines`) finishes them.
  ``Infinity`` stands for "never" (recovery) and "nothing there" (clearances). A resumed run
  refuses a folder whose rows were made by a policy of the same label with other settings.
* ``suite.json``: the perturbation ranges (a resumed run must use the same) and every
  platform (package, numpy and scipy versions, CPU) that wrote rows: rows are bit-equal
  only within one platform. Written atomically.
* ``summary.md``: means with 95% confidence intervals (Student t) per scenario and policy,
  and over all scenarios; the wall times in a separate table (they depend on the machine).
* ``figures/<scenario>.png``: the policies side by side on the first seed;
  ``figures/summary.png``: one point per policy.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import math
import os
import platform
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from .._validate import seed_value
from ..control.registry import describe_policy, make_policy, parse_policy_spec
from ..errors import InvalidArgumentError
from ..progress import Progress
from ..scenarios import get_scenario
from ..sim.metrics import contact_free
from ..sim.scenario import full_repr
from .engines import LocalEngine, make_tasks, single_threaded
from .episode import Perturbation, policy_settings, run_episode, run_episodes, timing

#: the most episodes one suite folder takes (its rows are held in memory: ~3 kB each)
MAX_EPISODES = 2_000_000

__all__ = ["Perturbation", "evaluate", "policy_settings", "read_rows", "resolve_policies", "run_episode",
           "summarize"]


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


def platform_info() -> dict:
    """What a row's bit-equality depends on: versions of the package and its numerics, and the CPU."""
    from importlib.metadata import PackageNotFoundError, version

    import scipy

    try:  # the compiled episode loop's compiler (formation_env.compiled); absent: the array code ran
        numba = version("numba")
    except PackageNotFoundError:
        numba = None
    return {"formation_env": version("formation_env"), "numpy": np.__version__, "scipy": scipy.__version__,
            "numba": numba, "python": platform.python_version(), "machine": platform.machine(), "cpu": _cpu_name()}


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def scenario_fingerprint(scenario) -> str:
    """A digest of everything a scenario says (its full repr, every array entry in full)."""
    return hashlib.sha256(full_repr(scenario).encode()).hexdigest()[:16]


def _check_manifest(out: Path, perturbation: Perturbation, scenarios: Sequence[str]) -> None:
    """Refuse a folder of another perturbation, or one whose rows were made on a scenario that has
    changed since under the same ID; record every platform that wrote to it.

    Rows are bit-equal only within one platform: a folder resumed elsewhere lists both.
    """
    path = out / "suite.json"
    want = dataclasses.asdict(perturbation)
    here = platform_info()
    prints = {sid: scenario_fingerprint(get_scenario(sid)) for sid in scenarios}
    have = {}
    if path.exists():
        try:
            have = json.loads(path.read_text())
        except json.JSONDecodeError:
            raise InvalidArgumentError(f"{path} is not JSON (torn or edited); a suite folder's suite.json "
                                       "holds its perturbation: restore it or use another --out") from None
        if not isinstance(have, dict) or have.get("perturbation") != want:
            raise InvalidArgumentError(
                f"{out} holds episodes of another suite ({have}); this run asks for {{'perturbation': {want}}}. "
                "Use another --out or the same perturbation.")
    known = have.get("scenarios", {})     # folders of release 0.1 have none: recorded from now on
    changed = sorted(sid for sid, fp in prints.items() if sid in known and known[sid] != fp)
    if changed:
        raise InvalidArgumentError(f"{out} holds episodes of {changed} as they were defined before; the scenario(s) "
                                   "changed since under the same ID. Use another --out, or a new version of the ID.")
    platforms = have.get("platforms", [])
    manifest = {"perturbation": want, "platforms": platforms if here in platforms else platforms + [here],
                "scenarios": {**known, **prints}}
    if manifest != have:  # something new to record
        write_atomic(path, json.dumps(manifest, indent=1) + "\n")


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a reader sees the old file or the new one, never a torn one."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class SpecFactory(functools.partial):
    """``(scenario, seed) -> policy`` of one registry spec, which it keeps as ``spec``."""

    @property
    def spec(self) -> str:
        return self.args[0]


def resolve_policies(specs: Sequence[str]) -> tuple[dict, dict]:
    """Factories ``(scenario, seed) -> policy`` and descriptions of policy specs, by label.

    Specs are ``[label=]name[:argument]`` of the policy registry
    (:func:`formation_env.list_policies`); unknown names and repeated labels are refused
    before anything runs. Each factory keeps its spec (``factory.spec``): engines send the
    spec, and the worker builds the policy.
    """
    factories, descriptions = {}, {}
    for spec in specs:
        if not isinstance(spec, str):
            raise InvalidArgumentError(f"a policy spec must be a string like 'nash-nsb-all', got {spec!r}")
        label, _, _ = parse_policy_spec(spec)
        if label in factories:
            raise InvalidArgumentError(f"policy {label!r} is named twice")
        descriptions[label] = describe_policy(spec)            # an unknown name fails here
        factories[label] = SpecFactory(make_policy, spec)
    return factories, descriptions


def evaluate(policies: Sequence[str] | Mapping[str, Callable], scenarios: Sequence[str], seeds: Sequence[int], out, *,
             perturbation: Perturbation | None = None, figures: bool = True, progress: bool | None = None,
             descriptions: Mapping[str, str] | None = None, engine=None) -> list[dict]:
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
    progress : bool or None
        Show a progress bar on stderr: always (True), never (False), on a terminal (None).
    descriptions : mapping of name -> str, optional
        One line per policy for the summary.
    engine : LocalEngine or RayEngine, optional
        Who runs the episodes (:mod:`formation_env.suite.engines`; default: this process).
        Engines other than this process need policy specs (the workers build the policies).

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
    for k in seeds:
        seed_value("an episode seed", k)
    size = len(policies) * len(scenarios) * len(seeds)
    if size > MAX_EPISODES:
        raise InvalidArgumentError(f"{size:,} episodes asked for; a suite holds at most {MAX_EPISODES:,} "
                                   "(split the seeds over several --out folders or --first-seed ranges)")
    for sid in scenarios:
        get_scenario(sid)  # unknown IDs fail now, with "did you mean", not halfway through
    perturbation = Perturbation() if perturbation is None else perturbation
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidArgumentError(f"--out {out} is a file; a suite's output is a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidArgumentError(f"cannot make the suite folder --out {out}: {exc.strerror}") from None
    with _one_writer(out):
        _check_manifest(out, perturbation, scenarios)
        path = out / "episodes.jsonl"
        done = {(r["policy"], r["scenario"], r["seed"]): r for r in read_rows(path)}
        _rewrite_if_torn(path, list(done.values()))
        _check_settings(policies, done, perturbation, path)
        _check_buildable(policies, scenarios[0], int(seeds[0]), perturbation)
        todo = [(p, s, int(k)) for s in scenarios for p in policies for k in seeds if (p, s, int(k)) not in done]
        with Progress(len(todo), "evaluating", enabled=progress) as bar, path.open("a") as fh:
            for batch in _rows(policies, todo, perturbation, engine):   # in the order they finish
                for row in batch:
                    fh.write(json.dumps(row) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
                for row in batch:
                    done[(row["policy"], row["scenario"], row["seed"])] = row
                bar.update(len(batch))
        rows = [done[(p, s, int(k))] for s in scenarios for p in policies for k in seeds]
        write_atomic(out / "summary.md", summarize(rows, descriptions))
        if figures:
            _figures(policies, scenarios, int(seeds[0]), perturbation, rows, out / "figures", progress)
        return rows


@contextlib.contextmanager
def _one_writer(out: Path):
    """Hold ``out/.lock`` while writing (a second evaluator on the folder would duplicate rows)."""
    from filelock import FileLock, Timeout

    lock = FileLock(str(out / ".lock"))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise InvalidArgumentError(f"{out} is being written by another evaluator (it holds {out / '.lock'}); "
                                   "wait for it to finish, or use another --out") from None
    try:
        yield
    finally:
        lock.release()


def _rows(policies: Mapping[str, Callable], todo: list, perturbation: Perturbation, engine):
    """The rows of ``todo``, batch by batch as the engine finishes them."""
    engine = LocalEngine(1) if engine is None else engine
    specs = {name: getattr(f, "spec", None) for name, f in policies.items()}
    in_process = isinstance(engine, LocalEngine) and engine.parallelism() == 1
    if not in_process and None in specs.values():
        raise InvalidArgumentError(
            f"the {engine.name} engine runs policies from registry specs, built in each worker; "
            f"{[n for n, s in specs.items() if s is None]} are factories of this process (register them "
            "with formation_env.register_policy, or run with one local worker)")
    if in_process and None in specs.values():
        # factories of this process: the tasks' cut, each task's seeds as one batch
        for task in make_tasks(todo, {name: name for name in policies}, perturbation, 1):
            with single_threaded():
                rows = [row for row, _ in run_episodes(task.policy, policies[task.policy], task.scenario_id,
                                                       task.seeds, perturbation)]
            yield rows
        return
    scenarios = {sid: get_scenario(sid) for _, sid, _ in todo}    # sent along: workers need no registry
    yield from engine.run(make_tasks(todo, specs, perturbation, engine.parallelism(), scenarios))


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


def _check_buildable(policies: Mapping[str, Callable], scenario_id: str, seed: int, perturbation) -> None:
    """Build every policy once before any episode runs: a missing extra or model fails now, by name."""
    sc = perturbation.apply(get_scenario(scenario_id), seed)
    for name, factory in policies.items():
        try:
            factory(sc, seed)
        except (ImportError, OSError) as exc:
            raise InvalidArgumentError(f"policy {name!r} cannot be built: {exc}") from None


def _rewrite_if_torn(path: Path, rows: list[dict]) -> None:
    """Drop a torn last line so that appending starts on a fresh line."""
    if path.exists() and path.stat().st_size and not path.read_bytes().endswith(b"\n"):
        write_atomic(path, "".join(json.dumps(r) + "\n" for r in rows))   # a kill now loses no row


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


def _free_share(group: list) -> str:
    return f"{100 * np.mean([contact_free(r) for r in group]):.0f}%"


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
    lines += ["\n## Wall time per policy call and episode (this machine; not part of the comparison)\n",
              "A policy serving a batch of seeds in one call is charged the call's time divided by the "
              "batch's rows.\n",
              "| policy | median [ms] | 90th percentile [ms] |", "|---|---:|---:|"]
    for p in policies:
        t = [timing(r) for r in rows if r["policy"] == p]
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
        share = 1.0 - float(np.mean([contact_free(r) for r in g]))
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

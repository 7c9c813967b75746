"""The bad-input harness: every public entry point given values it must refuse, and some it must take.

Each :class:`Case` is a call and what it must do: ``"refuse"`` (raise one of the package's
errors, :class:`formation_env.FormationEnvError`) or ``"accept"`` (return, with finite
numbers). ``tests/test_bad_inputs.py`` runs every case; ``python tests/bad_input_cases.py``
prints how each class came out (the counts quoted in the closing notes).
"""

from __future__ import annotations

import math
import sys
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from guards import Hang, no_hang
from gymnasium.error import Error as GymnasiumError

import formation_env as fe
from formation_env.errors import FormationEnvError

NAN, INF = math.nan, math.inf
SCENARIO = "Formation-StaticObstacle-v0"
#: values no real-valued field takes
NOT_REALS = {"nan": NAN, "inf": INF, "-inf": -INF, "str": "1", "None": None, "complex": 1j, "bool": True,
             "list": [1.0, 2.0]}


@dataclass(frozen=True)
class Case:
    group: str
    name: str
    call: Callable
    expect: str = "refuse"  # or "accept"


CASES: list[Case] = []


def case(group: str, name: str, expect: str = "refuse"):
    def add(fn):
        CASES.append(Case(group, name, fn, expect))
        return fn
    return add


def cases(group: str, items: dict, make: Callable, expect: str = "refuse") -> None:
    """One case per item: ``make(value)`` with each value of ``items`` (name -> value)."""
    for name, value in items.items():
        CASES.append(Case(group, name, lambda v=value: make(v), expect))


def tri(**kw):
    base = dict(offsets=[[0, 0], [-1, 0.5], [-1, -0.5]], edges=[(0, 1), (0, 2), (1, 2)])
    return fe.Formation(**{**base, **kw})


def scenario(**changes):
    return fe.get_scenario(SCENARIO, **changes)


def reference_run(sc):
    """The reference controller's costs and least clearance over one seeded episode of ``sc``."""
    res = fe.simulate(sc, fe.NashNSBBCPolicy(sc), seed=0)
    return [*res.player_costs, res.metrics["min_obstacle_clearance"]]


def small_env(**kw):
    return fe.parallel_env(SCENARIO, reference_info=False, **kw)


# ------------------------------------------------------------------ Formation
for field in ("running_weights", "terminal_weights"):
    cases(f"Formation.{field}", {**{k: [v, 1, 1] for k, v in NOT_REALS.items() if k != "list"},
                                 "negative": [-1, 1, 1], "zero": [0, 1, 1], "too few": [1, 1],
                                 "a number": 1.0, "a str": "111"},
          lambda v, f=field: tri(**{f: v}))
cases("Formation.offsets", {"nan": [[0, 0], [NAN, 0], [1, 1]], "inf": [[0, 0], [INF, 0], [1, 1]],
                            "1-d": [0, 1, 2], "3-d": np.zeros((3, 2, 1)), "4 columns": np.zeros((3, 4)),
                            "no rows": np.zeros((0, 2)), "strings": [["a", "b"]] * 3,
                            "leader off zero": [[1, 0], [0, 1], [2, 2]], "ragged": [[0, 0], [1], [2, 2]],
                            "complex": np.zeros((3, 2)) + 1j},
      lambda v: tri(offsets=v))
cases("Formation.edges", {"fractional": [(0, 1.2), (0.7, 2), (1, 2)], "strings": [("0", "1"), ("0", "2")],
                          "negative": [(0, -1), (0, 2)], "out of range": [(0, 3), (0, 1), (0, 2)],
                          "self-loop": [(0, 0), (0, 1), (0, 2)], "duplicate": [(0, 1), (1, 0), (0, 2)],
                          "triples": [(0, 1, 2)], "disconnected": [(0, 1)], "None": None, "a str": "01",
                          "bools": [(False, True), (False, True)], "nan": [(0, NAN), (0, 2)],
                          "ints": [0, 1]},
      lambda v: tri(edges=v))
cases("Formation.leader", {"float": 1.5, "str": "0", "bool": True, "negative": -1, "too large": 3,
                           "None": None},
      lambda v: tri(leader=v))
cases("Formation.name", {"int": 5, "None": None}, lambda v: tri(name=v))
cases("formation constructors", {"triangle rows 0": lambda: fe.triangle(0),
                                 "triangle rows 1.5": lambda: fe.triangle(1.5),
                                 "triangle spacing -1": lambda: fe.triangle(4, -1),
                                 "triangle spacing nan": lambda: fe.triangle(4, NAN),
                                 "triangle m 4": lambda: fe.triangle(4, m=4),
                                 "line n 0": lambda: fe.line(0), "line n '3'": lambda: fe.line("3"),
                                 "wedge angle nan": lambda: fe.wedge(2, 1.0, NAN),
                                 "wedge angle 0": lambda: fe.wedge(2, 1.0, 0.0),
                                 "grid cols 0": lambda: fe.grid(3, 0), "grid rows True": lambda: fe.grid(True, 3)},
      lambda f: f())
cases("Formation good", {"three vehicles": lambda: tri(), "one vehicle": lambda: fe.Formation([[0, 0]], []),
                         "1-d": lambda: fe.Formation([[0], [1]], [(0, 1)]), "numpy ints": lambda: tri(
                             edges=np.array([(0, 1), (0, 2)]))},
      lambda f: f().offsets, expect="accept")

# ------------------------------------------------------------------ Obstacle
cases("Obstacle.radius", {**{k: v for k, v in NOT_REALS.items()}, "zero": 0.0, "negative": -1.0},
      lambda v: fe.Obstacle((1.0, 2.0), v))
cases("Obstacle.center", {"nan": (NAN, 0), "inf": (INF, 0), "2-d": [[0, 0]], "str": "ab", "empty": [],
                          "scalar": 3.0, "None": None, "complex": (1j, 0), "4-d": (0, 0, 0, 0)},
      lambda v: fe.Obstacle(v, 1.0))
cases("Obstacle.velocity", {"nan": (NAN, 0), "wrong length": (1, 0, 0), "str": "ab", "huge": (1e300, 0),
                            "complex": (1j, 0)},
      lambda v: fe.Obstacle((0, 0), 1.0, v))
cases("Obstacle.appear_time", {"negative": -1.0, "nan": NAN, "inf": INF, "str": "2", "bool": True},
      lambda v: fe.Obstacle((0, 0), 1.0, appear_time=v))

# ------------------------------------------------------------------ RandomObstacles
for field in ("radius", "x", "y", "speed", "appear_ahead"):
    cases(f"RandomObstacles.{field}", {"reversed": (2.0, 1.0), "nan": (NAN, 1.0), "inf": (0.5, INF),
                                       "one value": (1.0,), "a number": 1.0, "str": "ab",
                                       "three": (0.1, 0.2, 0.3), "None": None},
          lambda v, f=field: fe.RandomObstacles(**{f: v}))
cases("RandomObstacles ranges", {"negative radius": dict(radius=(-0.5, 1.0)),
                                 "zero radius": dict(radius=(0.0, 1.0)),
                                 "negative speed": dict(speed=(-0.8, -0.2)),
                                 "negative appear_ahead": dict(appear_ahead=(-3.0, 1.0)),
                                 "count 0": dict(count=0), "count 1.5": dict(count=1.5),
                                 "count '4'": dict(count="4"), "count True": dict(count=True),
                                 "count huge": dict(count=10**9), "gap -1": dict(gap=-1.0),
                                 "gap nan": dict(gap=NAN), "gap str": dict(gap="1")},
      lambda kw: fe.RandomObstacles(**kw))
cases("RandomObstacles good", {"defaults": {}, "static speeds": dict(speed=(0.0, 0.0)),
                               "one obstacle": dict(count=1)},
      lambda kw: fe.RandomObstacles(**kw).count, expect="accept")

# ------------------------------------------------------------------ references
cases("StraightLine", {"start nan": lambda: fe.StraightLine((NAN, 0), (1, 0)),
                       "velocity wrong length": lambda: fe.StraightLine((0, 0), (1, 0, 0)),
                       "velocity str": lambda: fe.StraightLine((0, 0), "ab"),
                       "huge velocity in a scenario": lambda: scenario(reference=fe.StraightLine((0, 0), (1e300, 0))),
                       "huge start in a scenario": lambda: scenario(reference=fe.StraightLine((1e200, 0), (1, 0)))},
      lambda f: f())
cases("Circle", {"phase nan": lambda: fe.Circle((0, 0), 5.0, 1.0, phase=NAN),
                 "phase inf": lambda: fe.Circle((0, 0), 5.0, 1.0, phase=INF),
                 "phase str": lambda: fe.Circle((0, 0), 5.0, 1.0, phase="0"),
                 "speed 0": lambda: fe.Circle((0, 0), 5.0, 0.0),
                 "speed str": lambda: fe.Circle((0, 0), 5.0, "1"),
                 "speed None": lambda: fe.Circle((0, 0), 5.0, None),
                 "radius 0": lambda: fe.Circle((0, 0), 0.0, 1.0),
                 "1-d centre": lambda: fe.Circle((0,), 5.0, 1.0),
                 "speed bool": lambda: fe.Circle((0, 0), 5.0, True)},
      lambda f: f())
cases("Waypoints", {"one point": lambda: fe.Waypoints([[0, 0]], 1.0),
                    "repeated point": lambda: fe.Waypoints([[0, 0], [0, 0], [1, 1]], 1.0),
                    "speed 0": lambda: fe.Waypoints([[0, 0], [1, 1]], 0.0),
                    "nan point": lambda: fe.Waypoints([[0, 0], [NAN, 1]], 1.0),
                    "1-d points": lambda: fe.Waypoints([0, 1, 2], 1.0)},
      lambda f: f())
cases("references good", {"Circle": lambda: fe.Circle((0, 0), 5.0, -1.0, phase=1.0)(3.0),
                          "Waypoints": lambda: fe.Waypoints([[0, 0], [5, 1], [9, 0]], 1.0)(12.0)},
      lambda f: f(), expect="accept")

# ------------------------------------------------------------------ Scenario changes
for field in ("duration", "dt", "vehicle_radius", "u_max", "control_weight"):
    cases(f"Scenario.{field}", {**NOT_REALS, "zero": 0.0, "negative": -1.0},
          lambda v, f=field: scenario(**{f: v}))
for field in ("leader_weight", "leader_terminal_weight", "init_noise"):
    cases(f"Scenario.{field}", {**NOT_REALS, "negative": -1.0}, lambda v, f=field: scenario(**{f: v}))
cases("Scenario fields", {
    "dt > duration": dict(dt=50.0), "duration not a multiple of dt": dict(duration=10.05),
    "duration 1e7 s": dict(duration=1e7), "obstacles=Obstacle": dict(obstacles=fe.Obstacle((5, 0), 1.0)),
    "obstacles of ints": dict(obstacles=[1, 2]), "obstacles 3-d": dict(obstacles=(fe.Obstacle((5, 0, 0), 1.0),)),
    "obstacles a str": dict(obstacles="ab"), "formation a str": dict(formation="triangle"),
    "reference a tuple": dict(reference=(0, 1)), "reference 3-d": dict(reference=fe.StraightLine((0, 0, 0), (1, 0, 0))),
    "random_obstacles a dict": dict(random_obstacles={"count": 3}),
    "both obstacles and random": dict(random_obstacles=fe.RandomObstacles()),
    "reference_policy unknown": dict(reference_policy="nash-nsb-everything"),
    "description an int": dict(description=5), "unknown field": dict(colour="red"),
    "obstacle over the start": dict(obstacles=(fe.Obstacle((0.0, 0.0), 0.5),)),
    "coincident slots": dict(formation=tri(offsets=[[0, 0], [-1, 0.5], [-1, 0.5]])),
    "slots 0.15 m apart": dict(formation=tri(offsets=[[0, 0], [-1, 0.5], [-1, 0.35]])),
    "random obstacles over the start": dict(obstacles=(), random_obstacles=fe.RandomObstacles(
        count=2, x=(-0.5, 0.5), y=(-0.5, 0.5), radius=(1.0, 1.0), gap=0.0)),
}, lambda kw: fe.simulate(scenario(**kw), lambda s: np.zeros((1, 10, 2)), seed=0))
cases("Scenario unknown ID", {"typo": "Formation-MovingObstacle-v9", "empty": "", "an int": 3, "None": None},
      lambda v: fe.get_scenario(v))
cases("Scenario good", {"init_noise 0.3 (redrawn clear)": dict(init_noise=0.3),
                        "random obstacles near the start, noise": dict(obstacles=(), init_noise=0.2,
                                                                       random_obstacles=fe.RandomObstacles(
                                                                           count=2, x=(2.0, 6.0))),
                        "appearing obstacle over the path": dict(obstacles=(fe.Obstacle((5.0, 0.0), 0.5,
                                                                                        appear_time=1.0),))},
      lambda kw: reference_run(scenario(duration=2.0, **kw)), expect="accept")

# ------------------------------------------------------------------ policies
cases("NashNSBBCPolicy", {
    "scenario a name": lambda: fe.NashNSBBCPolicy("name"),
    "scenario an int": lambda: fe.NashNSBBCPolicy(3),
    "avoid unknown": lambda: fe.NashNSBBCPolicy(SCENARIO, avoid="some"),
    "params a dict": lambda: fe.NashNSBBCPolicy(SCENARIO, params={"horizon": 5}),
    "nsb a dict": lambda: fe.NashNSBBCPolicy(SCENARIO, nsb={"k_p": 1}),
    "saturate 'yes'": lambda: fe.NashNSBBCPolicy(SCENARIO, saturate="yes"),
}, lambda f: f())
cases("NashNSBParams", {"horizon 0": dict(horizon=0.0), "horizon nan": dict(horizon=NAN),
                        "horizon str": dict(horizon="10"), "safety_factor -1": dict(safety_factor=-1.0),
                        "safety_margin nan": dict(safety_margin=NAN), "avoid unknown": dict(avoid="x"),
                        "vehicle_safety_distance 0": dict(vehicle_safety_distance=0.0),
                        "saturate 1": dict(saturate=1), "nsb None": dict(nsb=None),
                        "allow_unstable 'no'": dict(allow_unstable="no"),
                        "broadcast 0": dict(broadcast_reference_acceleration=0)},
      lambda kw: fe.NashNSBParams(**kw))
cases("NSBParams", {"k_p 0": dict(k_p=0.0), "k_d nan": dict(k_d=NAN), "hysteresis -1": dict(hysteresis=-1.0),
                    "level unknown": dict(level="x"), "activation unknown": dict(activation="x"),
                    "enclose 'yes'": dict(enclose_clusters="yes"), "weight inf": dict(obstacle_weight=INF),
                    "lookahead -1": dict(lookahead=-1.0), "min_slide str": dict(min_slide="1"),
                    "cluster_gap bool": dict(cluster_gap=True)},
      lambda kw: fe.NSBParams(**kw))
cases("make_policy", {"unknown": "nash-everything", "empty label": "=zero", "empty": "", "int": 3,
                      "argument to a plain policy": "zero:5", "sb3 missing model": "sb3:/no/such/model.zip"},
      lambda spec: fe.make_policy(spec, SCENARIO))
cases("FunctionPolicy output", {
    "transposed (2, 10)": lambda s: np.zeros((2, 10)), "flat (20,)": lambda s: np.zeros(20),
    "nan": lambda s: np.full((1, 10, 2), NAN),
    "too large": lambda s: np.full((1, 10, 2), 50.0), "complex": lambda s: np.zeros((1, 10, 2)) + 1j,
    "None": lambda s: None, "strings": lambda s: np.full((1, 10, 2), "a"),
    "bool": lambda s: np.zeros((1, 10, 2), bool)},
      lambda fn: fe.simulate(scenario(duration=1.0), fn, seed=0))
cases("FunctionPolicy good", {"unbatched (10, 2) for one state (documented)": lambda s: np.zeros((10, 2)),
                             "float32": lambda s: np.zeros((1, 10, 2), np.float32),
                             "ints": lambda s: np.zeros((1, 10, 2), int)},
      lambda fn: fe.simulate(scenario(duration=1.0), fn, seed=0).player_costs, expect="accept")
cases("simulate", {"policy a str": lambda: fe.simulate(SCENARIO, "nash-nsb-all"),
                   "policy None": lambda: fe.simulate(SCENARIO, None),
                   "seed -1": lambda: fe.simulate(SCENARIO, lambda s: np.zeros((1, 10, 2)), seed=-1),
                   "seed 1.5": lambda: fe.simulate(SCENARIO, lambda s: np.zeros((1, 10, 2)), seed=1.5),
                   "seed 'ab'": lambda: fe.simulate(SCENARIO, lambda s: np.zeros((1, 10, 2)), seed="ab"),
                   "scenario None": lambda: fe.simulate(None, lambda s: np.zeros((1, 10, 2))),
                   "policy of another scenario": lambda: fe.simulate(
                       SCENARIO, fe.NashNSBBCPolicy("Formation-Free-v0", avoid="none"))},
      lambda f: f())


# ------------------------------------------------------------------ environments
def pz_step(action, before_reset=False, steps=1):
    env = small_env()
    if not before_reset:
        env.reset(seed=0)
    for _ in range(steps):
        out = env.step({a: action(a) for a in env.agents} if callable(action) else action)
    return out[1]


cases("PettingZoo actions", {
    "nan": lambda a: [NAN, 0.0], "too large": lambda a: [50.0, 0.0], "3 components": lambda a: [0, 0, 0],
    "complex": lambda a: [1j, 0], "bool": lambda a: [True, False], "str": lambda a: "ab",
    "None": lambda a: None, "ragged": lambda a: [[0.0], [0.0, 1.0]], "scalar": lambda a: 0.5,
    "not a dict": [[0.0, 0.0]] * 10, "missing agents": {"vehicle_0": [0.0, 0.0]}},
      pz_step)
cases("PettingZoo lifecycle", {
    "step before reset": lambda: pz_step(lambda a: [0.0, 0.0], before_reset=True),
    "step after the end": lambda: pz_step(lambda a: [0.0, 0.0], steps=401),
    "reset seed -1": lambda: small_env().reset(seed=-1), "reset seed 1.5": lambda: small_env().reset(seed=1.5),
    "reset seed 'ab'": lambda: small_env().reset(seed="ab"),
    "unknown option": lambda: small_env(colour="red"), "render_mode 'screen'": lambda: small_env(render_mode="screen"),
    "k_obstacles -1": lambda: small_env(k_obstacles=-1), "k_obstacles 1.5": lambda: small_env(k_obstacles=1.5),
    "sensing_range 0": lambda: small_env(sensing_range=0.0), "collision_penalty nan": lambda: small_env(
        collision_penalty=NAN), "max_episode_steps 0": lambda: small_env(max_episode_steps=0),
    "max_episode_steps 2.5": lambda: small_env(max_episode_steps=2.5),
    "reference_info 'yes'": lambda: fe.parallel_env(SCENARIO, reference_info="yes"),
    "reference unknown spec": lambda: fe.parallel_env(SCENARIO, reference="nash-everything"),
    "reference of another scenario": lambda: fe.parallel_env(SCENARIO, reference=fe.NashNSBBCPolicy(
        "Formation-Free-v0"))},
      lambda f: f())
cases("PettingZoo good", {"step within bounds": lambda: pz_step(lambda a: [1.0, -1.0]),
                          "reset options {}": lambda: small_env().reset(seed=0, options={})[0]["vehicle_0"]},
      lambda f: np.asarray(list(f().values()) if isinstance(f(), dict) else f(), float), expect="accept")


def gym_env(**kw):
    import gymnasium as gym
    return gym.make(SCENARIO, reference_info=False, **kw)


def gym_step(action, reset=True, steps=1):
    env = gym_env()
    if reset:
        env.reset(seed=0)
    for _ in range(steps):
        out = env.step(action)
    return out[1]


cases("Gymnasium", {
    "action (10,)": lambda: gym_step(np.zeros(10)), "action (2, 10)": lambda: gym_step(np.zeros((2, 10))),
    "action nan": lambda: gym_step(np.full((10, 2), NAN)), "action complex": lambda: gym_step(np.zeros((10, 2)) + 1j),
    "action bool": lambda: gym_step(np.zeros((10, 2), bool)), "action list of str": lambda: gym_step([["a", "b"]] * 10),
    "step before reset": lambda: gym_step(np.zeros((10, 2)), reset=False),
    "step after truncation": lambda: gym_step(np.zeros((10, 2)), steps=401),
    "reset options unknown": lambda: gym_env().reset(seed=0, options={"colour": 1}),
    "reset seed -5": lambda: gym_env().reset(seed=-5),
    "unknown make option": lambda: gym_env(colour="red"), "action_mode unknown": lambda: gym_env(action_mode="delta"),
    "unknown ID": lambda: __import__("gymnasium").make("Formation-NoSuch-v0")},
      lambda f: f())


def vec_env(**kw):
    return fe.FormationVectorEnv(3, scenario=SCENARIO, reference_info=False, **kw)


def _masked_reset(mask):
    env = vec_env(autoreset_mode="Disabled")
    env.reset(seed=0)
    env.reset(options={"reset_mask": mask})


def vec_step(action, reset=True):
    env = vec_env()
    if reset:
        env.reset(seed=0)
    return env.step(action)[1]


cases("vector env", {
    "num_envs 0": lambda: fe.FormationVectorEnv(0, scenario=SCENARIO),
    "num_envs 2.5": lambda: fe.FormationVectorEnv(2.5, scenario=SCENARIO),
    "num_envs huge": lambda: fe.FormationVectorEnv(10**9, scenario=SCENARIO),
    "reset seed 1.5": lambda: vec_env().reset(seed=1.5), "reset seed 'ab'": lambda: vec_env().reset(seed="ab"),
    "reset seeds too few": lambda: vec_env().reset(seed=[1, 2]), "reset seeds negative": lambda: vec_env().reset(
        seed=[1, 2, -3]),
    "step before reset": lambda: vec_step(np.zeros((3, 10, 2)), reset=False),
    "action (10, 2)": lambda: vec_step(np.zeros((10, 2))), "action (3, 2, 10)": lambda: vec_step(np.zeros((3, 2, 10))),
    "action nan": lambda: vec_step(np.full((3, 10, 2), NAN)), "action complex": lambda: vec_step(
        np.zeros((3, 10, 2)) + 1j),
    "reset options unknown": lambda: vec_env().reset(seed=0, options={"colour": 1}),
    "autoreset_mode 'sometimes'": lambda: vec_env(autoreset_mode="sometimes"),
    "autoreset_mode 1": lambda: vec_env(autoreset_mode=1),
    "reset_mask ints": lambda: _masked_reset([1, 0, 1]), "reset_mask too short": lambda: _masked_reset([True, False]),
    "reset_mask with next-step autoreset": lambda: vec_env().reset(options={"reset_mask": np.ones(3, bool)})},
      lambda f: f())

# ------------------------------------------------------------------ the suite
cases("Perturbation", {"obstacle_shift 50": dict(obstacle_shift=50.0), "position -1": dict(position=-1.0),
                       "radius_scale 1": dict(radius_scale=1.0), "speed_scale nan": dict(speed_scale=NAN),
                       "appear_shift str": dict(appear_shift="1"), "position 10": dict(position=10.0)},
      lambda kw: fe.Perturbation(**kw))
cases("episode()", {"policy a Policy": lambda: fe.episode(fe.NashNSBBCPolicy(SCENARIO), SCENARIO, 0),
                    "seed -1": lambda: fe.episode("zero", SCENARIO, -1),
                    "unknown scenario": lambda: fe.episode("zero", "Formation-Nope-v0", 0),
                    "empty label": lambda: fe.episode("=zero", SCENARIO, 0),
                    "perturbation a dict": lambda: fe.episode("zero", SCENARIO, 0, {"position": 0.1})},
      lambda f: f())


# ------------------------------------------------------------------ the command line and training configs
class Exit2(FormationEnvError):
    """The CLI printed a message and exited 2 (what it must do with bad input)."""


def cli(*argv, tmp=None):
    """``formation-env argv`` in this process: Exit2 for a refusal without a traceback."""
    import contextlib
    import io

    from formation_env.cli import main

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main([a.format(tmp=tmp) for a in argv])
    except SystemExit as exc:  # argparse's own refusals exit 2 with its usage message
        rc = exc.code
    if rc == 2 and "Traceback" not in err.getvalue() and err.getvalue().strip():
        raise Exit2(err.getvalue().strip().splitlines()[-1])
    return rc


def with_tmp(fn):
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        return fn(tmp)


cases("CLI", {
    "run unknown ID": ("run", "Formation-Nope-v0"), "run --seed -1": ("run", SCENARIO, "--seed", "-1"),
    "run --avoid some": ("run", SCENARIO, "--avoid", "some"),
    "evaluate --policies =zero": ("evaluate", "--policies", "=zero", "--seeds", "1", "--out", "{tmp}/s"),
    "evaluate --policies nope": ("evaluate", "--policies", "nope", "--seeds", "1", "--out", "{tmp}/s"),
    "evaluate --seeds 100000000": ("evaluate", "--seeds", "100000000", "--out", "{tmp}/s"),
    "evaluate --seeds 0": ("evaluate", "--seeds", "0", "--out", "{tmp}/s"),
    "evaluate --first-seed -5": ("evaluate", "--first-seed", "-5", "--out", "{tmp}/s"),
    "evaluate --out a file": ("evaluate", "--seeds", "1", "--out", "/etc/hostname"),
    "evaluate --out unwritable": ("evaluate", "--seeds", "1", "--out", "/proc/no/such"),
    "evaluate sb3 missing model": ("evaluate", "--policies", "sb3:/no/model.zip", "--seeds", "1", "--out", "{tmp}/s"),
    "evaluate --workers 0": ("evaluate", "--workers", "0", "--out", "{tmp}/s"),
    "evaluate --engine warp": ("evaluate", "--engine", "warp", "--out", "{tmp}/s"),
    "evaluate unknown scenario": ("evaluate", "--scenarios", "Formation-Nope-v0", "--out", "{tmp}/s"),
    "unknown command": ("fly",)},
      lambda argv: with_tmp(lambda tmp: cli(*argv, tmp=tmp)))


def train_config(tmp, text):
    import pathlib

    from train.run import TrainConfig

    path = pathlib.Path(tmp) / "c.json"
    path.write_text(text)
    return TrainConfig.from_file(path)


cases("training config", {
    "normalize 'yes'": '{"normalize": "yes"}', "total_steps 1.5": '{"total_steps": 1.5}',
    "num_envs 0": '{"num_envs": 0}', "seed -1": '{"seed": -1}', "eval_seeds a number": '{"eval_seeds": 5}',
    "eval_seeds negative": '{"eval_seeds": [1, -2]}', "algo unknown": '{"algo": "dqn"}',
    "mode unknown": '{"mode": "solo"}', "observation unknown": '{"observation": "pixels"}',
    "reward unknown": '{"reward": "win"}', "scenario unknown": '{"scenario": "Formation-Nope-v0"}',
    "scenario an int": '{"scenario": 3}', "collision_penalty nan": '{"collision_penalty": NaN}',
    "residual_scale 0": '{"residual_scale": 0}', "algo_kwargs a list": '{"algo_kwargs": [1]}',
    "learning_rate cos_1": '{"algo_kwargs": {"learning_rate": "cos_1"}}',
    "unknown key": '{"learning_rate": 1}', "not JSON": "{algo: ppo", "a list": "[1, 2]", "empty": "",
    "bc with residual": '{"mode": "residual", "bc_samples": 100}',
    "episode_steps 0": '{"episode_steps": 0}', "episode_steps 2.5": '{"episode_steps": 2.5}'},
      lambda text: with_tmp(lambda tmp: train_config(tmp, text)))
cases("training config good", {"ppo_joint": "train/configs/ppo_joint.json",
                               "sac_joint": "train/configs/sac_joint.json",
                               "ppo_free_kl_lin": "train/configs/ppo_free_kl_lin.json",
                               "ppo_free_kl_raw_ep100": "train/configs/ppo_free_kl_raw_ep100.json"},
      lambda path: __import__("train.run", fromlist=["TrainConfig"]).TrainConfig.from_file(path).total_steps,
      expect="accept")


def run(verbose: bool = False) -> tuple[list[tuple[Case, str, str]], Counter]:
    """Every case's outcome: ``clear error``, ``accepted`` (both right), or what went wrong."""
    out, tally = [], Counter()
    for c in CASES:
        outcome, detail = outcome_of(c)
        if verbose:
            print(f"{outcome:<24} {c.group} / {c.name}", file=sys.stderr, flush=True)
        out.append((c, outcome, detail))
        tally[outcome] += 1
    return out, tally


def outcome_of(c: Case, deadline: int = 60) -> tuple[str, str]:
    """``(outcome, detail)`` of one case, the call stopped after ``deadline`` seconds."""
    try:
        with no_hang(deadline):
            value = c.call()
    except Hang:
        return "hang", f"over {deadline} s"
    except (FormationEnvError, GymnasiumError) as exc:  # gym.make's own (unknown ID, step before reset)
        return ("clear error" if c.expect == "refuse" else "refused wrongly"), f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - the point: what else came out
        return "other exception", f"{type(exc).__name__}: {exc}"
    if c.expect == "refuse":
        return "silently accepted", repr(value)[:100]
    if not finite(value):
        return "accepted with NaN or inf", repr(value)[:100]
    return "accepted", repr(value)[:100]


def finite(value) -> bool:
    if isinstance(value, dict):
        return all(finite(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(finite(v) for v in value)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return True
    return bool(np.all(np.isfinite(arr)))


if __name__ == "__main__":
    import warnings

    warnings.simplefilter("ignore")
    results, tally = run(verbose="-v" in sys.argv)
    groups: dict[str, Counter] = {}
    for c, outcome, _ in results:
        groups.setdefault(c.group, Counter())[outcome] += 1
    for g, cnt in groups.items():
        print(f"{g:<40} " + ", ".join(f"{k} {v}" for k, v in sorted(cnt.items())))
    print(f"\n{len(results)} cases: " + ", ".join(f"{k} {v}" for k, v in sorted(tally.items())))
    bad = [(c, o, d) for c, o, d in results if o not in ("clear error", "accepted")]
    for c, o, d in bad:
        print(f"  {o:<24} {c.group} / {c.name}: {d[:150]}")
    sys.exit(1 if bad else 0)

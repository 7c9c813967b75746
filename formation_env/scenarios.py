"""Scenarios: one frozen dataclass per simulation, and the one registry of their IDs.

Every simulation of thesis Chapter 7 is registered here as ``Formation-<Name>-v0``. The
thesis gives the controller's parameters but not the geometry of its figures (obstacle
positions, sizes, speeds); the values below are ours, chosen to show what each figure shows,
and are documented in the README's scenario table.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ._validate import positive
from .errors import InvalidArgumentError, UnknownScenarioError, did_you_mean, reject_unknown
from .formation import Formation, triangle
from .nsb import NSBParams
from .obstacles import Obstacle
from .reference import Circle, StraightLine, Waypoints

#: least surface-to-surface gap [m] between two vehicles at the start of an episode
INITIAL_GAP = 0.1

@dataclass(frozen=True)
class RandomObstacles:
    """How a seeded scenario draws its obstacles (a seed gives one draw).

    ``count`` obstacles, each static, moving or appearing with equal chance, radius uniform
    in ``radius`` [m], centre (at the moment it matters) uniform in ``x`` × ``y`` [m] around
    the straight reference, moving ones at a speed uniform in ``speed`` [m/s] in a random
    direction (placed so they reach that centre when the leader's reference passes it),
    appearing ones showing up when the leader's reference is ``appear_ahead`` [m] before them.
    Obstacles keep surfaces at least ``gap`` [m] apart at every moment of the episode, so
    there is always a way between them (a draw that violates it is drawn again).
    """

    count: int = 4
    radius: tuple[float, float] = (0.3, 1.0)
    x: tuple[float, float] = (10.0, 28.0)
    y: tuple[float, float] = (-2.0, 2.0)
    speed: tuple[float, float] = (0.2, 0.8)
    appear_ahead: tuple[float, float] = (5.0, 8.0)
    gap: float = 1.5

    def __post_init__(self) -> None:
        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 1:
            raise InvalidArgumentError(f"count must be an int >= 1, got {self.count!r}")
        for name in ("radius", "x", "y", "speed", "appear_ahead"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise InvalidArgumentError(f"{name} must be a finite (low, high) range, got {(lo, hi)}")
        if self.radius[0] <= 0:
            raise InvalidArgumentError(f"radius range must be > 0, got {self.radius}")
        positive("gap", self.gap, allow_zero=True)

    def draw(self, rng: np.random.Generator, ref_speed: float, duration: float) -> tuple[Obstacle, ...]:
        """Draw the obstacles for one episode of ``duration`` [s] from ``rng``."""
        times = np.linspace(0.0, duration, int(duration / 0.25) + 1)
        out: list[Obstacle] = []
        misses = 0
        for _ in range(1000 * self.count):
            if len(out) == self.count:
                return tuple(out)
            cand = self._one(rng, ref_speed)
            path = cand.center + np.outer(times, cand.velocity)
            if all(np.min(np.linalg.norm(path - (o.center + np.outer(times, o.velocity)), axis=1))
                   >= cand.radius + o.radius + self.gap for o in out):
                out.append(cand)
                misses = 0
            else:
                misses += 1
                if misses == 200:  # the ones placed leave no room: start the set again
                    out, misses = [], 0
        raise InvalidArgumentError(f"could not place {self.count} obstacles {self.gap} m apart in the "
                                   f"given ranges; widen x or y, or lower count or gap")

    def _one(self, rng: np.random.Generator, ref_speed: float) -> Obstacle:
        r = rng.uniform(*self.radius)
        cx, cy = rng.uniform(*self.x), rng.uniform(*self.y)
        kind = rng.integers(3)
        if kind == 0:
            return Obstacle((cx, cy), r)
        if kind == 1:
            ang, sp = rng.uniform(0, 2 * math.pi), rng.uniform(*self.speed)
            vel = sp * np.array([math.cos(ang), math.sin(ang)])
            return Obstacle(np.array([cx, cy]) - vel * (cx / ref_speed), r, vel)
        t_app = max((cx - rng.uniform(*self.appear_ahead)) / ref_speed, 0.0)
        return Obstacle((cx, cy), r, appear_time=t_app)


@dataclass(frozen=True)
class Scenario:
    """One simulation: formation, reference, obstacles, game and avoidance parameters.

    Parameters
    ----------
    id : str
        Registered ID, ``Formation-<Name>-v0``.
    formation : Formation
    reference : StraightLine, Circle or Waypoints
        The leader's reference trajectory; every slot is ``reference + offset``.
    obstacles : tuple of Obstacle
    duration : float
        Episode length [s].
    dt : float
        Sample time [s] (thesis: 0.1).
    horizon : float
        Game horizon T [s] (thesis: 10).
    leader_weight, leader_terminal_weight, control_weight : float
        g_1, h_1f and R_ii = r I (thesis: 5, 5, 1).
    avoid : {"all", "leader", "none"}
        Default avoidance mode of the reference controller.
    safety_factor, safety_margin : float
        Safety radius ``d = safety_factor * r + safety_margin`` in ``avoid="all"`` mode.
    leader_safety_factor, leader_safety_margin : float
        The same for ``avoid="leader"`` (thesis: d = 3 r in Fig. 7.2, d = r in Fig. 7.5).
    nsb : NSBParams
    vehicle_radius : float
        Vehicles are discs of this radius [m] for the collision metrics.
    vehicle_safety_distance : float
        In ``avoid="all"`` mode vehicles also keep this distance [m] from each other
        (centre to centre).
    u_max : float
        Acceleration bound per component [m/s^2].
    init_noise : float
        Initial positions are the slots plus uniform noise in ±init_noise [m] per axis,
        drawn from the episode's seed.
    random_obstacles : RandomObstacles or None
        If set, ``obstacles`` is drawn per seed (see :meth:`realize`).
    description, thesis_figures : str
    """

    id: str
    formation: Formation
    reference: StraightLine | Circle | Waypoints
    obstacles: tuple[Obstacle, ...] = ()
    duration: float = 40.0
    dt: float = 0.1
    horizon: float = 10.0
    leader_weight: float = 5.0
    leader_terminal_weight: float = 5.0
    control_weight: float = 1.0
    avoid: str = "all"
    safety_factor: float = 1.0
    safety_margin: float = 0.6
    leader_safety_factor: float = 3.0
    leader_safety_margin: float = 0.0
    nsb: NSBParams = field(default_factory=NSBParams)
    vehicle_radius: float = 0.1
    vehicle_safety_distance: float = 0.5
    u_max: float = 10.0
    init_noise: float = 0.0
    random_obstacles: RandomObstacles | None = None
    description: str = ""
    thesis_figures: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.formation, Formation):
            raise TypeError(f"formation must be a Formation, got {type(self.formation).__name__}")
        if not isinstance(self.reference, (StraightLine, Circle, Waypoints)):
            raise TypeError(f"reference must be a StraightLine, Circle or Waypoints, got "
                            f"{type(self.reference).__name__}")
        if self.reference.dim != self.formation.dim:
            raise InvalidArgumentError(f"reference has dimension {self.reference.dim} but the "
                                       f"formation has m = {self.formation.dim}")
        obs = tuple(self.obstacles)
        for k, ob in enumerate(obs):
            if not isinstance(ob, Obstacle):
                raise TypeError(f"obstacles[{k}] must be an Obstacle, got {type(ob).__name__}")
            if ob.center.shape[0] != self.formation.dim:
                raise InvalidArgumentError(f"obstacles[{k}] has dimension {ob.center.shape[0]}, "
                                           f"expected m = {self.formation.dim}")
        object.__setattr__(self, "obstacles", obs)
        for name in ("duration", "dt", "horizon", "safety_factor", "leader_safety_factor",
                     "vehicle_radius", "vehicle_safety_distance", "u_max"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        for name in ("leader_weight", "leader_terminal_weight", "safety_margin",
                     "leader_safety_margin", "init_noise"):
            object.__setattr__(self, name, positive(name, getattr(self, name), allow_zero=True))
        object.__setattr__(self, "control_weight", positive("control_weight", self.control_weight))
        if self.avoid not in ("all", "leader", "none"):
            raise InvalidArgumentError(f"avoid must be 'all', 'leader' or 'none', got {self.avoid!r}")
        if not isinstance(self.nsb, NSBParams):
            raise TypeError(f"nsb must be an NSBParams, got {type(self.nsb).__name__}")
        if self.dt > self.duration:
            raise InvalidArgumentError(f"dt ({self.dt}) must not exceed duration ({self.duration})")
        steps = self.duration / self.dt
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise InvalidArgumentError(f"duration ({self.duration}) must be a whole number of "
                                       f"steps dt ({self.dt})")
        if self.random_obstacles is not None and obs:
            raise InvalidArgumentError("give either obstacles or random_obstacles, not both")

    # ------------------------------------------------------------- derived quantities
    @property
    def n_steps(self) -> int:
        """Steps per episode."""
        return int(round(self.duration / self.dt))

    @property
    def n_obstacle_slots(self) -> int:
        """K: obstacle slots of the state vector."""
        return self.random_obstacles.count if self.random_obstacles else len(self.obstacles)

    def desired(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired slots ``p_d (..., N, m)``, velocities ``v_d (..., N, m)``, ``a_ref (..., m)``."""
        p, v, a = self.reference(t)
        off = self.formation.offsets
        return p[..., None, :] + off, v[..., None, :] + np.zeros_like(off), a

    def realize(self, rng: np.random.Generator) -> Scenario:
        """This scenario with its random parts drawn from ``rng`` (itself if none)."""
        if self.random_obstacles is None:
            return self
        speed = float(np.linalg.norm(self.reference(0.0)[1]))
        drawn = self.random_obstacles.draw(rng, max(speed, 1e-3), self.duration)
        return dataclasses.replace(self, obstacles=drawn, random_obstacles=None)

    def initial_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Initial positions and velocities (N, m): slots at t = 0 plus ``init_noise``.

        The noise is drawn again (up to 1000 times) until no two vehicles start closer than
        ``INITIAL_GAP`` (surface to surface): an episode never starts in a collision.
        """
        p0, v, _ = self.desired(0.0)
        if self.init_noise <= 0:
            return p0, v
        n = p0.shape[0]
        off_diag = ~np.eye(n, dtype=bool)
        for _ in range(1000):
            p = p0 + rng.uniform(-self.init_noise, self.init_noise, size=p0.shape)
            d = np.linalg.norm(p[:, None] - p[None], axis=-1)[off_diag]
            if n < 2 or d.min() >= 2 * self.vehicle_radius + INITIAL_GAP:
                return p, v
        raise InvalidArgumentError(f"init_noise = {self.init_noise} m puts two vehicles within {INITIAL_GAP} m "
                                   "of each other in 1000 draws; lower it or space the formation wider")


# ----------------------------------------------------------------------- registry
_REGISTRY: dict[str, Scenario] = {}


def register(scenario: Scenario) -> Scenario:
    """Add a scenario under its ID; IDs must look like ``Formation-<Name>-v<k>``."""
    parts = scenario.id.split("-")
    if len(parts) != 3 or parts[0] != "Formation" or not parts[2].startswith("v") \
            or not parts[2][1:].isdigit() or not parts[1]:
        raise InvalidArgumentError(f"scenario IDs look like 'Formation-<Name>-v0', got {scenario.id!r}")
    if scenario.id in _REGISTRY:
        raise InvalidArgumentError(f"scenario {scenario.id!r} is already registered")
    _REGISTRY[scenario.id] = scenario
    return scenario


def list_scenarios() -> list[str]:
    """Every registered scenario ID, in registration order."""
    return list(_REGISTRY)


def get_scenario(scenario_id: str, **overrides) -> Scenario:
    """The registered scenario ``scenario_id``, optionally with fields replaced.

    Raises
    ------
    UnknownScenarioError
        For an unknown ID, with the closest registered IDs.
    TypeError
        For an override that is not a field of :class:`Scenario`.
    """
    if not isinstance(scenario_id, str):
        raise TypeError(f"scenario_id must be a str, got {type(scenario_id).__name__}")
    try:
        sc = _REGISTRY[scenario_id]
    except KeyError:
        raise UnknownScenarioError(
            f"no scenario {scenario_id!r} is registered.{did_you_mean(scenario_id, _REGISTRY)} "
            f"Known IDs: formation_env.list_scenarios()"
        ) from None
    if overrides:
        reject_unknown("scenario field", overrides, [f.name for f in dataclasses.fields(Scenario)
                                                     if f.name != "id"])
        sc = dataclasses.replace(sc, **overrides)
    return sc


# ------------------------------------------------------------------ thesis scenarios
_TRI = triangle(4, 1.0)
_LINE = StraightLine((0.0, 0.0), (1.0, 0.0))


def _thesis(name: str, figures: str, description: str, obstacles=(), **kw) -> Scenario:
    return register(Scenario(id=f"Formation-{name}-v0", formation=_TRI, reference=_LINE,
                             obstacles=tuple(obstacles), thesis_figures=figures,
                             description=description, **kw))


_STATIC = (Obstacle((15.0, -0.3), 1.5),)
_ONCOMING = dict(center=(40.0, -0.5), velocity=(-1.5, 0.0))

_thesis("Free", "-", "No obstacles; the team starts off its slots (init_noise) and converges.",
        init_noise=0.5)
_thesis("StaticObstacleLeader", "7.2-7.4", "Static obstacle; only the leader avoids, d = 3r: "
        "the whole triangle goes round it, shape intact.", _STATIC, avoid="leader")
_thesis("StaticObstacleLeaderTight", "7.5", "Static obstacle; only the leader avoids, d = r: "
        "followers run into the obstacle.", _STATIC, avoid="leader", leader_safety_factor=1.0)
_thesis("StaticObstacle", "7.6-7.8", "Static obstacle; every vehicle avoids: the formation "
        "opens round it and closes again.", _STATIC)
_thesis("MovingObstacle", "7.9-7.12", "Small obstacle moving toward the formation.",
        [Obstacle((35.0, 0.3), 0.4, (-1.0, 0.0))])
_thesis("CrossingObstacle", "7.13-7.16", "Small obstacle crossing the formation's path.",
        [Obstacle((20.0, -10.0), 0.4, (0.0, 0.5))])
_thesis("SameDirectionObstacle", "7.17-7.20", "Small, slower obstacle moving in the formation's "
        "direction; the team overtakes it.", [Obstacle((8.0, 0.3), 0.4, (0.4, 0.0))])
_thesis("OncomingSmallObstacle", "7.21-7.24", "Small fast obstacle head-on at a follower's lane "
        "(the thesis reports a graze here).", [Obstacle(radius=0.25, **_ONCOMING)])
_thesis("OncomingBigObstacle", "7.25-7.28", "The same with a bigger obstacle.",
        [Obstacle(radius=0.8, **_ONCOMING)])
_thesis("AppearingSmallObstacle", "7.29-7.32", "A small obstacle appears 5 m ahead of the leader.",
        [Obstacle((18.0, 0.2), 0.4, appear_time=13.0)])
_thesis("AppearingBigObstacle", "7.33-7.36", "A bigger obstacle appears 6 m ahead of the leader.",
        [Obstacle((18.0, 0.2), 1.0, appear_time=12.0)])
_thesis("TwoObstaclesSideBySide", "7.37-7.40", "Two static obstacles side by side.",
        [Obstacle((15.0, 2.0), 0.5), Obstacle((15.0, -2.0), 0.5)])
_thesis("TwoObstaclesInLine", "7.41-7.44", "Two static obstacles one after the other.",
        [Obstacle((12.0, 0.3), 0.7), Obstacle((24.0, -0.5), 0.7)])
register(Scenario(id="Formation-RandomObstacles-v0", formation=_TRI, reference=_LINE,
                  random_obstacles=RandomObstacles(), thesis_figures="-",
                  description="Seeded mix of static, moving and appearing obstacles."))

#: IDs of the scenarios that reproduce thesis figures.
THESIS_SCENARIOS = tuple(i for i, s in _REGISTRY.items() if s.thesis_figures != "-")

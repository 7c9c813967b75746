"""A scenario: one frozen dataclass describing a task (team, formation, reference, obstacles).

A scenario says what is to be done and how it is scored, nothing about how a controller does
it: the controller's settings (horizon, who avoids, safety radii, NSB gains) live on the
controller (:class:`formation_env.control.NashNSBParams`). The registered scenarios are in
:mod:`formation_env.scenarios`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .._validate import positive
from ..errors import InvalidArgumentError
from .formation import Formation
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
    """One task: the team and its formation, the reference, the obstacles and the scoring.

    Parameters
    ----------
    id : str
        Registered ID, Gymnasium style: ``[namespace/]Name-v<version>``
        (``Formation-<Name>-v0`` for the package's own).
    formation : Formation
    reference : StraightLine, Circle or Waypoints
        The leader's reference trajectory; every slot is ``reference + offset``.
    obstacles : tuple of Obstacle
    duration : float
        Episode length [s].
    dt : float
        Sample time [s] (thesis: 0.1).
    leader_weight, leader_terminal_weight, control_weight : float
        The players' cost weights g_1, h_1f and R_ii = r I (thesis: 5, 5, 1); with the
        formation's edge weights they define the game and the environments' rewards.
    vehicle_radius : float
        Vehicles are discs of this radius [m] for the contact metrics.
    u_max : float
        Acceleration bound per component [m/s^2].
    init_noise : float
        Initial positions are the slots plus uniform noise in ±init_noise [m] per axis,
        drawn from the episode's seed.
    random_obstacles : RandomObstacles or None
        If set, ``obstacles`` is drawn per seed (see :meth:`realize`).
    reference_policy : str
        Name, in the policy registry (:func:`formation_env.list_policies`), of the controller
        the environments use as this task's reference (``reference_info``, residual mode):
        the thesis's configuration for the figure the scenario reproduces.
    description, thesis_figures : str
    """

    id: str
    formation: Formation
    reference: StraightLine | Circle | Waypoints
    obstacles: tuple[Obstacle, ...] = ()
    duration: float = 40.0
    dt: float = 0.1
    leader_weight: float = 5.0
    leader_terminal_weight: float = 5.0
    control_weight: float = 1.0
    vehicle_radius: float = 0.1
    u_max: float = 10.0
    init_noise: float = 0.0
    random_obstacles: RandomObstacles | None = None
    reference_policy: str = "nash-nsb-all"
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
        for name in ("duration", "dt", "vehicle_radius", "u_max", "control_weight"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        for name in ("leader_weight", "leader_terminal_weight", "init_noise"):
            object.__setattr__(self, name, positive(name, getattr(self, name), allow_zero=True))
        for name in ("id", "reference_policy", "description", "thesis_figures"):
            if not isinstance(getattr(self, name), str):
                raise TypeError(f"{name} must be a str, got {type(getattr(self, name)).__name__}")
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

"""A scenario: one frozen dataclass describing a task (team, formation, reference, obstacles).

A scenario says what is to be done and how it is scored, nothing about how a controller does
it: the controller's settings (horizon, who avoids, safety radii, NSB gains) live on the
controller (:class:`formation_env.control.NashNSBParams`). The registered scenarios are in
:mod:`formation_env.scenarios`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass

import numpy as np

from .._validate import MAX_MAGNITUDE, at_most, integer, positive, real_range, text
from ..errors import ArgumentTypeError, InvalidArgumentError
from .formation import Formation
from .obstacles import Obstacle
from .reference import Circle, StraightLine, Waypoints

#: least surface-to-surface gap [m] between two vehicles, or a vehicle and an obstacle, at the
#: start of an episode
INITIAL_GAP = 0.1
#: most candidate obstacles one RandomObstacles draw tries
MAX_DRAWS = 20_000
#: most steps of an episode (duration / dt)
MAX_STEPS = 10**9
#: most obstacles a RandomObstacles draws (each is a slot of every state vector)
MAX_RANDOM_OBSTACLES = 256

@dataclass(frozen=True)
class RandomObstacles:
    """How a seeded scenario draws its obstacles (a seed gives one draw).

    ``count`` obstacles, each static, moving or appearing with equal chance, radius uniform
    in ``radius`` [m], centre (at the moment it matters) uniform in ``x`` × ``y`` [m] around
    the straight reference, moving ones at a speed uniform in ``speed`` [m/s] in a random
    direction (placed so they reach that centre when the leader's reference passes it),
    appearing ones showing up when the leader's reference is ``appear_ahead`` [m] before them.
    Obstacles keep surfaces at least ``gap`` [m] apart at every moment of the episode, so
    there is always a way between them (a draw that violates it is drawn again), and none
    present at t = 0 is drawn over the team's start (see :meth:`Scenario.realize`).
    """

    count: int = 4
    radius: tuple[float, float] = (0.3, 1.0)
    x: tuple[float, float] = (10.0, 28.0)
    y: tuple[float, float] = (-2.0, 2.0)
    speed: tuple[float, float] = (0.2, 0.8)
    appear_ahead: tuple[float, float] = (5.0, 8.0)
    gap: float = 1.5

    def __post_init__(self) -> None:
        integer("count", self.count, low=1, high=MAX_RANDOM_OBSTACLES)
        for name in ("radius", "x", "y", "speed", "appear_ahead"):
            # speeds are magnitudes (the direction is drawn), appear_ahead a distance ahead
            low = 0.0 if name in ("speed", "appear_ahead") else None
            object.__setattr__(self, name, real_range(name, getattr(self, name), low=low))
        if self.radius[0] <= 0:
            raise InvalidArgumentError(f"radius range must be > 0, got {self.radius}")
        object.__setattr__(self, "gap", positive("gap", self.gap, allow_zero=True))

    def draw(self, rng: np.random.Generator, ref_speed: float, duration: float, *,
             clear_of: tuple[np.ndarray, float] | None = None) -> tuple[Obstacle, ...]:
        """Draw the obstacles for one episode of ``duration`` [s] from ``rng``.

        ``clear_of = (points (N, m), distance)``: an obstacle present at t = 0 whose surface
        comes within ``distance`` of a point is drawn again (the team's start).
        """
        times = np.linspace(0.0, duration, int(duration / 0.25) + 1)
        out: list[Obstacle] = []
        paths = np.zeros((0, len(times), 2))  # the placed obstacles' centres at every time
        radii = np.zeros(0)
        misses = 0
        for _ in range(min(1000 * self.count, MAX_DRAWS)):  # bounded: an impossible count fails in ~1 s
            if len(out) == self.count:
                return tuple(out)
            cand = self._one(rng, ref_speed)
            if clear_of is not None and cand.appear_time == 0 and np.min(np.linalg.norm(
                    clear_of[0] - cand.center, axis=1)) < cand.radius + clear_of[1]:
                misses += 1
                continue
            path = cand.center + np.outer(times, cand.velocity)
            if np.all(np.linalg.norm(path - paths, axis=2).min(axis=1) >= cand.radius + radii + self.gap):
                out.append(cand)
                paths, radii = np.concatenate([paths, path[None]]), np.append(radii, cand.radius)
                misses = 0
            else:
                misses += 1
                if misses == 200:  # the ones placed leave no room: start the set again
                    out, misses = [], 0
                    paths, radii = paths[:0], radii[:0]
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



def full_repr(obj) -> str:
    """``repr(obj)`` with every array entry in full and every float exactly: equal text, equal value."""
    with np.printoptions(threshold=sys.maxsize, floatmode="unique"):
        return repr(obj)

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
            raise ArgumentTypeError(f"formation must be a Formation, got {type(self.formation).__name__}")
        if isinstance(self.obstacles, Obstacle):
            raise ArgumentTypeError("obstacles must be a tuple of Obstacle; wrap a single one: obstacles=(ob,)")
        if isinstance(self.obstacles, (str, bytes)) or not hasattr(self.obstacles, "__iter__"):
            raise ArgumentTypeError(f"obstacles must be a tuple of Obstacle, got {type(self.obstacles).__name__}")
        if self.random_obstacles is not None and not isinstance(self.random_obstacles, RandomObstacles):
            raise ArgumentTypeError(f"random_obstacles must be a RandomObstacles or None, got "
                                    f"{type(self.random_obstacles).__name__}")
        if not isinstance(self.reference, (StraightLine, Circle, Waypoints)):
            raise ArgumentTypeError(f"reference must be a StraightLine, Circle or Waypoints, got "
                            f"{type(self.reference).__name__}")
        if self.reference.dim != self.formation.dim:
            raise InvalidArgumentError(f"reference has dimension {self.reference.dim} but the "
                                       f"formation has m = {self.formation.dim}")
        obs = tuple(self.obstacles)
        for k, ob in enumerate(obs):
            if not isinstance(ob, Obstacle):
                raise ArgumentTypeError(f"obstacles[{k}] must be an Obstacle, got {type(ob).__name__}")
            if ob.center.shape[0] != self.formation.dim:
                raise InvalidArgumentError(f"obstacles[{k}] has dimension {ob.center.shape[0]}, "
                                           f"expected m = {self.formation.dim}")
        object.__setattr__(self, "obstacles", obs)
        scale = "the package's scale is metres and seconds"
        for name in ("duration", "dt", "vehicle_radius", "u_max", "control_weight"):
            object.__setattr__(self, name, at_most(name, positive(name, getattr(self, name)), MAX_MAGNITUDE, scale))
        for name in ("leader_weight", "leader_terminal_weight", "init_noise"):
            object.__setattr__(self, name, at_most(name, positive(name, getattr(self, name), allow_zero=True),
                                                   MAX_MAGNITUDE, scale))
        for name in ("id", "reference_policy", "description", "thesis_figures"):
            text(name, getattr(self, name))
        if self.dt > self.duration:
            raise InvalidArgumentError(f"dt ({self.dt}) must not exceed duration ({self.duration})")
        steps = self.duration / self.dt
        if steps > MAX_STEPS:
            raise InvalidArgumentError(f"duration / dt = {steps:.3g} steps; at most {MAX_STEPS:.0e} are allowed "
                                       f"(a larger dt or a shorter duration)")
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise InvalidArgumentError(f"duration ({self.duration}) must be a whole number of "
                                       f"steps dt ({self.dt})")
        if self.random_obstacles is not None and obs:
            raise InvalidArgumentError("give either obstacles or random_obstacles, not both")
        self._check_reference_scale()
        self._check_start()

    def _check_reference_scale(self) -> None:
        """The slots stay within the package's scale over the episode (else costs overflow)."""
        t = np.linspace(0.0, self.duration, 1001)  # lines are linear, circles and splines smooth
        for what, x in zip(("position", "velocity", "acceleration"), self.desired(t), strict=True):
            big = np.abs(x).max()
            if not big <= MAX_MAGNITUDE:  # NaN fails too
                raise InvalidArgumentError(f"the reference's {what} reaches {big:g} within the episode; the "
                                           f"package's scale is metres and seconds (at most {MAX_MAGNITUDE:g})")

    def _check_start(self) -> None:
        """Refuse a task whose slots touch, or whose start is in contact, as no draw can mend it."""
        p0 = self.desired(0.0)[0]
        n, r = p0.shape[0], self.vehicle_radius
        if n > 1:
            d = np.linalg.norm(p0[:, None] - p0[None], axis=-1) + np.diag(np.full(n, np.inf))
            i, j = np.unravel_index(np.argmin(d), d.shape)
            least = 2 * r + (INITIAL_GAP if self.init_noise == 0 else 0.0)
            if d[i, j] < least:
                raise InvalidArgumentError(
                    f"the slots of vehicles {min(i, j)} and {max(i, j)} are {d[i, j]:.3g} m apart (centres); "
                    f"vehicles of radius {r:g} m need {least:.3g} m there to start "
                    f"{'out of contact' if self.init_noise else f'{INITIAL_GAP} m apart with init_noise = 0'}")
        if self.init_noise == 0:
            for k, ob in enumerate(self.obstacles):
                gap = np.linalg.norm(p0 - ob.center, axis=1) - ob.radius - r
                if ob.appear_time == 0 and gap.min() < INITIAL_GAP:
                    raise InvalidArgumentError(
                        f"obstacles[{k}] is {gap.min():.3g} m from vehicle {int(np.argmin(gap))} at t = 0 "
                        f"(surfaces); an episode must start at least {INITIAL_GAP} m clear: move it or "
                        f"let it appear later")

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

    def start_room(self, init_noise: float | None = None) -> float:
        """How far [m] an obstacle present at t = 0 must stay from a slot (surface to centre): the
        vehicle, the start gap and the largest initial noise (a diagonal); the scenario's noise by default."""
        noise = self.init_noise if init_noise is None else init_noise
        return self.vehicle_radius + INITIAL_GAP + noise * math.sqrt(self.formation.dim)

    def realize(self, rng: np.random.Generator) -> Scenario:
        """This scenario with its random parts drawn from ``rng`` (itself if none)."""
        if self.random_obstacles is None:
            return self
        speed = float(np.linalg.norm(self.reference(0.0)[1]))
        drawn = self.random_obstacles.draw(rng, max(speed, 1e-3), self.duration,
                                           clear_of=(self.desired(0.0)[0], self.start_room()))
        return dataclasses.replace(self, obstacles=drawn, random_obstacles=None)

    def initial_state(self, rng: np.random.Generator, slots=None) -> tuple[np.ndarray, np.ndarray]:
        """Initial positions and velocities (N, m): slots at t = 0 plus ``init_noise``.

        The noise is drawn again (up to 1000 times) until no two vehicles, and no vehicle and
        obstacle present at t = 0, start closer than ``INITIAL_GAP`` (surface to surface): an
        episode never starts in a collision (without noise, construction refuses such a start).
        ``slots`` is ``desired(0.0)``'s first two arrays when the caller has them (the batched
        core computes them once for all its rows; they are read, never written).
        """
        p0, v = self.desired(0.0)[:2] if slots is None else (slots[0].copy(), slots[1].copy())
        if self.init_noise <= 0:
            return p0, v
        n, r = p0.shape[0], self.vehicle_radius
        off_diag = ~np.eye(n, dtype=bool)
        present = [ob for ob in self.obstacles if ob.appear_time == 0]
        centres = np.array([ob.center for ob in present]).reshape(len(present), p0.shape[1])
        radii = np.array([ob.radius for ob in present])
        for _ in range(1000):
            p = p0 + rng.uniform(-self.init_noise, self.init_noise, size=p0.shape)
            d = np.linalg.norm(p[:, None] - p[None], axis=-1)[off_diag]
            if n > 1 and d.min() < 2 * r + INITIAL_GAP:
                continue
            if present and (np.linalg.norm(p[:, None] - centres[None], axis=-1) - radii - r).min() < INITIAL_GAP:
                continue
            return p, v
        raise InvalidArgumentError(f"init_noise = {self.init_noise} m puts a vehicle within {INITIAL_GAP} m of "
                                   "another vehicle or an obstacle in 1000 draws; lower it, space the formation "
                                   "wider or move the obstacle")

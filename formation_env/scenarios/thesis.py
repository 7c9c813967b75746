"""The registered scenarios: every simulation of thesis Chapter 7, and a seeded random one.

Each is registered as ``Formation-<Name>-v0``. The thesis gives the controller's parameters
but not the geometry of its figures (obstacle positions, sizes, speeds); the values below are
ours, chosen to show what each figure shows, and are documented in the README's scenario
table. A scenario's ``reference_policy`` names the thesis's controller configuration for that
figure (:mod:`formation_env.control.nash_nsb`'s presets).
"""

from __future__ import annotations

from ..sim.formation import triangle
from ..sim.obstacles import Obstacle
from ..sim.reference import StraightLine
from ..sim.scenario import RandomObstacles, Scenario
from .registry import get_scenario, list_scenarios, register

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
        "the whole triangle goes round it, shape intact.", _STATIC,
        reference_policy="nash-nsb-leader-3r")
_thesis("StaticObstacleLeaderTight", "7.5", "Static obstacle; only the leader avoids, d = r: "
        "the leader grazes it and four followers run into it.", _STATIC,
        reference_policy="nash-nsb-leader-r")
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
_thesis("TwoObstaclesSideBySide", "-", "Release 0.1's side-by-side pair, kept for comparison: the obstacles "
        "only reach the rear corners and the leader's avoidance never engages.",
        [Obstacle((15.0, 2.0), 0.5), Obstacle((15.0, -2.0), 0.5)])
register(Scenario(id="Formation-TwoObstaclesSideBySide-v1", formation=_TRI, reference=_LINE,
                  obstacles=(Obstacle((15.0, 0.9), 0.6), Obstacle((15.0, -2.4), 0.6)), thesis_figures="7.37-7.40",
                  description="Two static obstacles side by side across the team's path, 2.1 m apart: the "
                              "leader avoids one, the formation splits round both."))
_thesis("TwoObstaclesInLine", "7.41-7.44", "Two static obstacles one after the other.",
        [Obstacle((12.0, 0.3), 0.7), Obstacle((24.0, -0.5), 0.7)])
register(Scenario(id="Formation-RandomObstacles-v0", formation=_TRI, reference=_LINE,
                  random_obstacles=RandomObstacles(), thesis_figures="-",
                  description="Seeded mix of static, moving and appearing obstacles."))

#: IDs of the scenarios this package registers (users may register more).
BUILTIN_SCENARIOS = tuple(list_scenarios())
#: IDs of the scenarios that reproduce thesis figures.
THESIS_SCENARIOS = tuple(i for i in list_scenarios() if get_scenario(i).thesis_figures != "-")

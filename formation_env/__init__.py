"""formation_env: formation keeping among obstacles, with a Nash-game reference controller.

>>> import formation_env
>>> sc = formation_env.get_scenario("Formation-MovingObstacle-v0")
>>> policy = formation_env.NashNSBBCPolicy(sc, avoid="all")
>>> result = formation_env.simulate(sc, policy, seed=0)
>>> env = formation_env.parallel_env("Formation-MovingObstacle-v0")        # PettingZoo
>>> import gymnasium as gym
>>> env = gym.make("Formation-MovingObstacle-v0")                          # Gymnasium
"""

from .episode import EnvOptions
from .errors import (
                     DisconnectedGraphError,
                     FormationEnvError,
                     InvalidArgumentError,
                     NoEquilibriumError,
                     ShapeError,
                     UnknownScenarioError,
)
from .formation import Formation, grid, line, triangle, wedge
from .game import FormationGame, GameSolution
from .gym_env import FormationEnv
from .gym_registration import register_all as _register_all
from .metrics import compute_metrics
from .nsb import NSBParams
from .observations import ObservationLayout
from .obstacles import Obstacle
from .pettingzoo_env import FormationParallelEnv, parallel_env
from .policy import NashNSBBCPolicy, PolicyStep
from .reference import Circle, StraightLine, Waypoints
from .scenarios import RandomObstacles, Scenario, get_scenario, list_scenarios, register
from .simulate import SimulationResult, simulate
from .state import StateLayout
from .vector_env import FormationVectorEnv

_register_all()

__version__ = "0.1.0"

__all__ = [
    "EnvOptions", "FormationEnv", "FormationParallelEnv", "FormationVectorEnv", "ObservationLayout",
    "parallel_env", "Circle", "DisconnectedGraphError", "Formation", "FormationEnvError", "FormationGame",
    "GameSolution", "InvalidArgumentError", "NSBParams", "NashNSBBCPolicy", "NoEquilibriumError",
    "Obstacle", "PolicyStep", "RandomObstacles", "Scenario", "ShapeError", "SimulationResult",
    "StateLayout", "StraightLine", "UnknownScenarioError", "Waypoints", "compute_metrics",
    "get_scenario", "grid", "line", "list_scenarios", "register", "simulate", "triangle", "wedge",
]

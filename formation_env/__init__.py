"""formation_env: formation keeping among obstacles, with a Nash-game reference controller.

>>> import formation_env
>>> sc = formation_env.get_scenario("Formation-MovingObstacle-v0")
>>> policy = formation_env.NashNSBBCPolicy(sc, avoid="all")
>>> result = formation_env.simulate(sc, policy, seed=0)
>>> env = formation_env.parallel_env("Formation-MovingObstacle-v0")        # PettingZoo
>>> import gymnasium as gym
>>> env = gym.make("Formation-MovingObstacle-v0")                          # Gymnasium

Layers (each imports only those above it in this list): :mod:`.compiled` (numba kernels on
plain arrays, the twins of the control layer's laws and of the core's per-step costs: one
step of the reference, a whole episode; it imports nothing else of the package), :mod:`.sim` (physics, the task,
the batched core), :mod:`.scenarios` (the scenario registry), :mod:`.control` (the policy
interface and registry, the game, NSB, the reference controller), :mod:`.envs` (the step
pipeline and the front ends), :mod:`.suite` (evaluation and figures), :mod:`.cli`.
"""

from .control import PRESETS as NASH_NSB_PRESETS
from .control import (
    FormationGame,
    FunctionPolicy,
    GameSolution,
    NashNSBBCPolicy,
    NashNSBParams,
    NSBParams,
    Policy,
    PolicyStep,
    describe_policy,
    list_policies,
    make_policy,
    register_policy,
)
from .envs.episode import Episodes
from .envs.gym_env import FormationEnv
from .envs.observations import ObservationLayout
from .envs.options import EnvOptions
from .envs.pettingzoo_env import FormationParallelEnv, env, parallel_env
from .envs.simulate import SimulationResult, simulate, simulate_batch
from .envs.vector_env import FormationVectorEnv
from .errors import (
    ArgumentTypeError,
    DisconnectedGraphError,
    FormationEnvError,
    InvalidArgumentError,
    NoEquilibriumError,
    PolicyMismatchError,
    ShapeError,
    UnknownPolicyError,
    UnknownScenarioError,
    UnstableSamplingError,
)
from .scenarios import get_scenario, list_scenarios, register
from .sim.formation import Formation, grid, line, triangle, wedge
from .sim.metrics import compute_metrics, contact_free
from .sim.obstacles import Obstacle
from .sim.reference import Circle, StraightLine, Waypoints
from .sim.scenario import RandomObstacles, Scenario
from .sim.state import StateLayout
from .suite.episode import Perturbation, episode, episodes

__version__ = "0.2.0.dev0"

__all__ = [
    "ArgumentTypeError", "Circle", "DisconnectedGraphError", "EnvOptions", "Episodes", "Formation", "FormationEnv",
    "FormationEnvError", "FormationGame", "FormationParallelEnv", "FormationVectorEnv", "FunctionPolicy",
    "GameSolution", "InvalidArgumentError", "NASH_NSB_PRESETS", "NSBParams", "NashNSBBCPolicy",
    "NashNSBParams", "NoEquilibriumError", "ObservationLayout", "Obstacle", "Policy", "PolicyMismatchError",
    "PolicyStep", "RandomObstacles", "Scenario", "ShapeError", "SimulationResult", "StateLayout",
    "StraightLine", "UnknownPolicyError", "UnknownScenarioError", "UnstableSamplingError", "Waypoints",
    "Perturbation", "compute_metrics", "contact_free", "describe_policy", "env", "episode", "episodes", "get_scenario",
    "grid", "line", "list_policies", "list_scenarios",
    "make_policy", "parallel_env", "register", "register_policy", "simulate", "simulate_batch", "triangle", "wedge",
]

"""Episodes on the batched core: the step logic every environment front end shares.

One :class:`Episodes` holds B rows of a scenario and computes, in one place and in this
order, everything a step produces: the running costs of the state the action is taken in,
the step itself, the contacts of the state reached, rewards, termination, truncation, the
observations and the reference controller's action for the state reached.

Reward of vehicle i for a step (thesis eq. 14/18, its own running cost, negated)::

    r_i = -dt * (e^T G_i e + u_i^T R_ii u_i) - collision_penalty * [i in contact]

with e = z - z_d the team's error before the step, G_i the player's weight of the game
(formation edges incident to i, and the leader's tracking term), u_i the applied
acceleration, and "in contact" meaning, after the step, touching a present obstacle or
another vehicle. Summed over an episode, -r_i is the Riemann sum of player i's running cost
J_i plus the penalties, so an RL policy and the Nash controller are scored alike.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ._validate import positive
from .core import BatchCore
from .errors import InvalidArgumentError, reject_unknown
from .observations import ObservationLayout
from .policy import AVOID_MODES, NashNSBBCPolicy, batch_mask
from .scenarios import Scenario, get_scenario


@dataclass(frozen=True)
class EnvOptions:
    """Options shared by the PettingZoo, Gymnasium and vector environments.

    Parameters
    ----------
    terminate_on_collision : bool
        End the episode (terminated) when a vehicle touches an obstacle or another vehicle.
    collision_penalty : float
        Subtracted from a vehicle's reward for every step it ends in contact.
    k_obstacles : int
        Obstacle slots in each local observation.
    sensing_range : float
        Largest surface distance [m] at which a vehicle sees an obstacle.
    reference_info : bool
        Put the reference controller's action in the infos (costs one controller call per
        step; turn off for speed when nothing reads it).
    reference_avoid : {"all", "leader", "none"} or None
        Avoidance mode of that reference controller; the scenario's by default.
    max_episode_steps : int or None
        Truncation length; the scenario's by default.
    """

    terminate_on_collision: bool = False
    collision_penalty: float = 1.0
    k_obstacles: int = 3
    sensing_range: float = 5.0
    reference_info: bool = True
    reference_avoid: str | None = None
    max_episode_steps: int | None = None

    def __post_init__(self) -> None:
        for name in ("terminate_on_collision", "reference_info"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
        positive("collision_penalty", self.collision_penalty, allow_zero=True)
        if self.reference_avoid is not None and self.reference_avoid not in AVOID_MODES:
            raise InvalidArgumentError(f"reference_avoid must be one of {AVOID_MODES} or None, "
                                       f"got {self.reference_avoid!r}")


def make_options(options: dict) -> EnvOptions:
    """:class:`EnvOptions` from keyword arguments; unknown ones are refused by name."""
    reject_unknown("environment option", options, [f.name for f in dataclasses.fields(EnvOptions)])
    return EnvOptions(**options)


def resolve_scenario(scenario) -> Scenario:
    """A Scenario from a registered ID or a Scenario."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str):
        return get_scenario(scenario)
    raise TypeError(f"scenario must be a registered ID or a Scenario, got {type(scenario).__name__}")


#: the infos every step has, per vehicle (the reference's action and NSB flags come on top
#: when the reference runs)
INFO_KEYS = frozenset({"cost_formation", "cost_tracking", "cost_control", "obstacle_clearance",
                       "vehicle_clearance", "obstacle_contact", "vehicle_contact", "slot_error",
                       "applied_action"})


class Episodes:
    """B rows of episodes of one scenario under the options of :class:`EnvOptions`."""

    def __init__(self, scenario, num_envs: int, options: EnvOptions, *, need_reference: bool = False) -> None:
        self.scenario = resolve_scenario(scenario)
        self.options = options
        self.core = BatchCore(self.scenario, num_envs, max_episode_steps=options.max_episode_steps)
        self.obs_layout = ObservationLayout(self.scenario.formation, options.k_obstacles, options.sensing_range)
        self.with_reference = bool(options.reference_info or need_reference)
        self.reference = NashNSBBCPolicy(self.scenario, avoid=options.reference_avoid) if self.with_reference \
            else None
        self.infos: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ views
    def state(self) -> np.ndarray:
        return self.core.state()

    def local_observations(self) -> np.ndarray:
        c = self.core
        _, ov, pres = c.obstacles()
        return self.obs_layout.from_geometry(c.geometry(), c.v, ov, c.obs_radius, pres, c.surfaces())

    # ------------------------------------------------------------------ transitions
    def reset(self, rows=None, seeds=None, rngs=None) -> None:
        self.core.reset(rows, seeds, rngs)
        zero = np.zeros((self.core.B, self.core.N))
        self._update_infos(rows, {"formation": zero, "tracking": zero, "control": zero})

    def step(self, action, *, residual: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance every row; returns ``(rewards (B, N), terminated (B,), truncated (B,))``."""
        c, opt, dt = self.core, self.options, self.scenario.dt
        u = c.check_action(action, "residual action" if residual else "action")
        if residual:
            u = np.clip(self.infos["reference_action"] + u, -self.scenario.u_max, self.scenario.u_max)
        costs = c.running_costs(u)
        c.step(u)
        obs_clear, veh_clear = c.clearances()
        step_costs = {k: dt * x for k, x in costs.items()}                  # the infos' terms, x dt
        self._update_infos(None, step_costs, u, obs_clear, veh_clear)
        contact = self.infos["obstacle_contact"] | self.infos["vehicle_contact"]
        rewards = step_costs["formation"] + step_costs["tracking"]
        rewards += step_costs["control"]
        np.negative(rewards, out=rewards)
        if opt.collision_penalty:  # where=: no product with a bool array (the same values)
            np.subtract(rewards, opt.collision_penalty, out=rewards, where=contact)
        truncated = c.steps >= c.max_episode_steps
        if opt.terminate_on_collision:
            terminated = contact.any(axis=1)
            truncated &= ~terminated
        else:
            terminated = np.zeros(c.B, bool)
        return rewards, terminated, truncated

    def _update_infos(self, rows, costs, applied=None, obs_clear=None, veh_clear=None) -> None:
        """Infos of the current state; ``rows`` (None: all) are updated, the others kept."""
        c = self.core
        if obs_clear is None:
            obs_clear, veh_clear = c.clearances()
        new = {
            "cost_formation": costs["formation"], "cost_tracking": costs["tracking"],
            "cost_control": costs["control"], "obstacle_clearance": obs_clear,
            "vehicle_clearance": veh_clear, "obstacle_contact": obs_clear < 0,
            "vehicle_contact": veh_clear < 0, "slot_error": c.slot_errors(),
            "applied_action": np.zeros((c.B, c.N, c.m)) if applied is None else applied,
        }
        if self.with_reference:
            out = self.reference.act(c.state())
            new["reference_action"], new["nsb_active"] = out.u, out.nsb_active
        if rows is None or not self.infos:  # fresh arrays every step: callers may keep them
            self.infos = new
        else:
            chosen = np.isin(np.arange(c.B), rows)
            self.infos = {k: np.where(batch_mask(chosen, v), v, self.infos[k]) for k, v in new.items()}

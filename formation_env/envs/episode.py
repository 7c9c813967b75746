"""Episodes on the batched core: the step logic every environment front end shares.

One :class:`Episodes` holds B rows of a scenario and computes, in one place and in this
order, everything a step produces: the running costs of the state the action is taken in,
the step itself, the contacts of the state reached, rewards, termination, truncation, the
observations and the reference controller's action for the state reached. :func:`simulate`,
the PettingZoo, Gymnasium and vector environments and the SB3 adapter all step through
:meth:`Episodes.step`: a new front end should too.

Reward of vehicle i for a step (thesis eq. 14/18, its own running cost, negated)::

    r_i = -dt * (e^T G_i e + u_i^T R_ii u_i) - collision_penalty * [i in contact]

with e = z - z_d the team's error before the step, G_i the player's weight of the game
(formation edges incident to i, and the leader's tracking term), u_i the applied
acceleration, and "in contact" meaning, after the step, touching a present obstacle or
another vehicle. Summed over an episode, -r_i is the Riemann sum of player i's running cost
J_i plus the penalties, so an RL policy and the Nash controller are scored alike.
"""

from __future__ import annotations

import numpy as np

from ..control.nash_nsb import PRESETS
from ..control.registry import check_policy_spec
from ..errors import ArgumentTypeError, FormationEnvError, InvalidArgumentError
from ..scenarios.registry import resolve_scenario
from ..sim.core import BatchCore
from ..sim.state import batch_mask
from ..threads import batch_threads
from .observations import ObservationLayout
from .options import EnvOptions, build_reference

#: the infos every step has, per vehicle (the reference's action and safety flags come on top
#: when the reference runs: ``reference_action``, ``reference_safety_active``)
INFO_KEYS = frozenset({"cost_formation", "cost_tracking", "cost_control", "obstacle_clearance",
                       "vehicle_clearance", "obstacle_contact", "vehicle_contact", "slot_error",
                       "applied_action"})


class Episodes:
    """B rows of episodes of one scenario under the options of :class:`EnvOptions`.

    Parameters
    ----------
    scenario : str or Scenario
    num_envs : int
        B, the number of rows.
    options : EnvOptions, optional
    need_reference : bool
        Run the reference controller even without ``options.reference_info`` (residual mode).
    """

    def __init__(self, scenario, num_envs: int = 1, options: EnvOptions | None = None, *,
                 need_reference: bool = False) -> None:
        self.scenario = resolve_scenario(scenario)
        self.options = options = EnvOptions() if options is None else options
        if not isinstance(options, EnvOptions):
            raise ArgumentTypeError(f"options must be an EnvOptions, got {type(options).__name__}")
        try:  # a scenario naming a reference nobody registered is refused even when it does not run
            check_policy_spec(self.scenario.reference_policy)
        except FormationEnvError as exc:
            raise InvalidArgumentError(f"scenario {self.scenario.id!r} has reference_policy "
                                       f"{self.scenario.reference_policy!r}: {exc}") from None
        self.core = BatchCore(self.scenario, num_envs, max_episode_steps=options.max_episode_steps)
        self.obs_layout = ObservationLayout.from_options(self.scenario.formation, options)
        self.with_reference = bool(options.wants_reference_info or need_reference)
        #: the reference controller (a Policy) the infos and residual actions use, or None
        self.reference = build_reference(self.scenario, options) if self.with_reference else None
        self.infos: dict[str, np.ndarray] = {}
        self.started = False

    # ------------------------------------------------------------------ views
    def safety_radius(self, obs_r):
        """Safety radii of the reference controller (of the scenario's preset when it does not run)."""
        if self.reference is not None:
            return self.reference.safety_radius(obs_r)
        preset = PRESETS.get(self.scenario.reference_policy)
        return None if preset is None else preset.safety_radius(obs_r)

    def state(self) -> np.ndarray:
        """The global state of every row, (B, state_dim) float64."""
        return self.core.state()

    def local_observations(self) -> np.ndarray:
        """Every vehicle's local observation, (B, N, obs_dim) float32."""
        c = self.core
        _, ov, pres = c.obstacles()
        return self.obs_layout.from_geometry(c.geometry(), c.v, ov, c.obs_radius, pres, c.surfaces(), p=c.p)

    # ------------------------------------------------------------------ transitions
    def reset(self, rows=None, seeds=None, rngs=None, scenarios=None) -> None:
        """Start new episodes in ``rows`` (all by default); see :meth:`BatchCore.reset`."""
        with batch_threads(self.options.blas_threads, self.options.kernel_threads, self.core.B):
            self._reset(rows, seeds, rngs, scenarios)

    def _reset(self, rows, seeds, rngs, scenarios=None) -> None:
        self.core.reset(rows, seeds, rngs, scenarios)
        if rows is None and self.reference is not None:
            self.reference.reset()
        self.started = True
        zero = np.zeros((self.core.B, self.core.N))
        self._update_infos(rows, {"formation": zero, "tracking": zero, "control": zero})

    def step(self, action, *, residual: bool = False, what: str | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance every row; returns ``(rewards (B, N), terminated (B,), truncated (B,))``.

        ``action`` (B, N, m) are accelerations, or with ``residual`` corrections added to the
        reference's command (the sum limited to ±u_max); ``what`` names it in errors.
        """
        if not self.started:
            raise InvalidArgumentError("step() before reset(): call reset() first")
        with batch_threads(self.options.blas_threads, self.options.kernel_threads, self.core.B):
            return self._step(action, residual, what)

    def _step(self, action, residual: bool, what: str | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c, opt, dt = self.core, self.options, self.scenario.dt
        u = c.check_action(action, what or ("residual action" if residual else "action"))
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
            new["reference_action"], new["reference_safety_active"] = out.u, out.safety_active
        if rows is None or not self.infos:  # fresh arrays every step: callers may keep them
            self.infos = new
        else:
            chosen = np.isin(np.arange(c.B), rows)
            self.infos = {k: np.where(batch_mask(chosen, v), v, self.infos[k]) for k, v in new.items()}

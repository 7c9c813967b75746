"""Floors: no action at all, and uniformly random actions."""

from __future__ import annotations

import numpy as np

from formation_env import Policy, PolicyStep
from formation_env._validate import seed_value
from formation_env.control.policy import RolloutPlan


class ZeroPolicy(Policy):
    """Zero acceleration: every vehicle keeps its initial velocity."""

    description = "zero acceleration"
    batches_rows = True

    def rollout_plan(self):
        """The compiled loop's ``"zero"`` law (for this class itself, not a subclass)."""
        N = self.layout.n
        return RolloutPlan("zero", np.zeros((N, 2 * N))) if type(self) is ZeroPolicy else None

    def _act(self, states):
        B, (N, m) = states.shape[0], (self.layout.n, self.layout.m)
        u = np.zeros((B, N, m))
        none = np.zeros((B, N), bool)
        return PolicyStep(u=u, u_nominal=u, safety_active=none, saturated=none)


class RandomPolicy(Policy):
    """Accelerations drawn uniformly from ``[-u_max, u_max]`` per axis.

    Parameters
    ----------
    scenario : Scenario
    seed : int or None
        Seeds the draws; :meth:`reset` starts the same sequence again.
    """

    description = "uniform random accelerations in ±u_max"

    def __init__(self, scenario, seed: int | None = 0) -> None:
        super().__init__(scenario)
        self.seed = seed_value("seed", seed)
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def _act(self, states):
        B, (N, m) = states.shape[0], (self.layout.n, self.layout.m)
        lim = self.scenario.u_max
        u = self._rng.uniform(-lim, lim, size=(B, N, m))
        none = np.zeros((B, N), bool)
        return PolicyStep(u=u, u_nominal=u, safety_active=none, saturated=none)

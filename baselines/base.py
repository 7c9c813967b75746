"""What every baseline shares with :class:`formation_env.NashNSBBCPolicy`: the call interface."""

from __future__ import annotations

import numpy as np

from formation_env import PolicyStep, Scenario, StateLayout


class Policy:
    """A controller acting from the global state (:mod:`formation_env.state`).

    ``policy(state)`` maps ``(state_dim,) -> (N, m)`` and ``(B, state_dim) -> (B, N, m)``;
    ``policy.act(state)`` returns every signal as a batched :class:`~formation_env.PolicyStep`
    (``u_nash`` holds the nominal command before any safety layer, ``nsb_active`` whether that
    layer changed a vehicle's command); ``policy.reset()`` forgets any memory.
    Subclasses implement ``_act(states (B, dim)) -> PolicyStep``.
    """

    #: short description shown in the evaluation reports
    description = ""

    def __init__(self, scenario: Scenario) -> None:
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        self.scenario = scenario
        f = scenario.formation
        self.layout = StateLayout(f.n_vehicles, f.dim, scenario.n_obstacle_slots)

    def __call__(self, state) -> np.ndarray:
        arr, batched = self.layout.validate(state)
        u = self._act(arr).u
        return u if batched else u[0]

    def act(self, state) -> PolicyStep:
        """Like calling the policy, but return every intermediate signal (always batched)."""
        arr, _ = self.layout.validate(state)
        return self._act(arr)

    def reset(self) -> None:
        """Forget any memory (none by default)."""

    def _act(self, states: np.ndarray) -> PolicyStep:
        raise NotImplementedError

    def _saturate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Commands clipped to ±u_max (the actuator limit) and which vehicles hit it."""
        lim = self.scenario.u_max
        return np.clip(u, -lim, lim), (np.abs(u) > lim).any(axis=-1)

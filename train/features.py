"""What a learner observes beyond the env's own observation (no SB3 or torch at import).

The SB3 adapter builds these during training and :class:`train.policies.TrainedPolicy` again
from the state at evaluation: one function, so the two stay the same bit for bit.
"""

from __future__ import annotations

import numpy as np


def reference_features(u_ref: np.ndarray, u_max: float) -> np.ndarray:
    """What a residual policy observes of the reference: its commands (B, N, m) / u_max, flat float32."""
    return (u_ref / u_max).reshape(u_ref.shape[0], -1).astype(np.float32)


def critic_features(states: np.ndarray, n_vehicles: int) -> np.ndarray:
    """What a centralised critic observes for each vehicle: its copy's global state (B, state_dim)
    and the vehicle's one-hot index, (B N, state_dim + N) float32, vehicle-major within a copy."""
    B = states.shape[0]
    rows = np.repeat(np.asarray(states, np.float32), n_vehicles, axis=0)
    return np.concatenate([rows, np.tile(np.eye(n_vehicles, dtype=np.float32), (B, 1))], axis=1)

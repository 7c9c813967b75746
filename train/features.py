"""What a learner observes beyond the env's own observation (no SB3 or torch at import).

The SB3 adapter builds these during training and :class:`train.policies.TrainedPolicy` again
from the state at evaluation: one function, so the two stay the same bit for bit.
"""

from __future__ import annotations

import numpy as np


def reference_features(u_ref: np.ndarray, u_max: float) -> np.ndarray:
    """What a residual policy observes of the reference: its commands (B, N, m) / u_max, flat float32."""
    return (u_ref / u_max).reshape(u_ref.shape[0], -1).astype(np.float32)


def critic_dim(layout) -> int:
    """Length of :func:`critic_features` for a state layout (of a zero state: one source of the layout)."""
    return critic_features(np.zeros((1, layout.dim)), layout, 0).shape[1]


def critic_features(states: np.ndarray, layout, leader: int) -> np.ndarray:
    """What a centralised critic observes for each vehicle: its copy's global state in the team's
    frame, and the vehicle's one-hot index; (B N, :func:`critic_dim`) float32, vehicle-major.

    The team's frame: every vehicle's error ``[p - p_d, v - v_d]`` (what the players' costs are
    made of), the obstacles relative to the leader's slot and its velocity (radii, presence;
    absent ones zero), and the reference's acceleration. The global state's absolute positions
    and time are left out: the costs do not depend on them, and they grow without bound along
    an episode, which no running normalisation follows.
    """
    s = layout.unpack(np.atleast_2d(states))
    B, N = s["p"].shape[:2]
    here = s["obs_present"][..., None].astype(float)
    parts = [s["e"].reshape(B, -1),
             ((s["obs_p"] - s["p_d"][:, leader, None]) * here).reshape(B, -1),
             ((s["obs_v"] - s["v_d"][:, leader, None]) * here).reshape(B, -1),
             s["obs_r"] * s["obs_present"], s["obs_present"].astype(float), s["a_ref"]]
    team = np.repeat(np.concatenate(parts, axis=1).astype(np.float32), N, axis=0)
    return np.concatenate([team, np.tile(np.eye(N, dtype=np.float32), (B, 1))], axis=1)

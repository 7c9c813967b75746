"""What a learner observes beyond the env's own observation (no SB3 or torch at import).

The SB3 adapter builds these during training and :class:`train.policies.TrainedPolicy` again
from the state at evaluation: one function, so the two stay the same bit for bit.
"""

from __future__ import annotations

import numpy as np


def reference_features(u_ref: np.ndarray, u_max: float) -> np.ndarray:
    """What a residual policy observes of the reference: its commands (B, N, m) / u_max, flat float32."""
    return (u_ref / u_max).reshape(u_ref.shape[0], -1).astype(np.float32)

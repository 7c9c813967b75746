r"""Consensus formation control with an artificial potential field: the classical baseline.

Formation part (PD on relative errors, normalised by degree, the leader pinned to the
reference). With ``e_i = p_i - p_d,i`` and ``\dot e_i = v_i - v_ref``,

.. math::
    \bar e_i = \frac{\sum_{j \in N_i} \lambda_{ij} (e_i - e_j) + g_i e_i}{\sum_{j \in N_i} \lambda_{ij} + g_i},
    \qquad u_i = a_{ref} - k_p \bar e_i - k_d \dot{\bar e}_i ,

with the formation's running weights ``lambda`` and ``g_i`` the game's leader weight g for the
leader, 0 otherwise.
Normalising by degree keeps the eigenvalues of the closed loop in (0, 2] whatever the graph,
so the gains stay stable at the 0.1 s sample time.

Obstacle part (Khatib's potential): vehicle i is pushed away from every present obstacle k
whose surface clearance ``rho`` is below ``rho_0``,

.. math::
    f_{ik} = \eta \left(\frac{1}{\rho} - \frac{1}{\rho_0}\right) \frac{1}{\rho^2} \hat n_{ik},

``n_ik`` the unit vector from the obstacle to the vehicle; the other vehicles repel the same
way with their own ``eta_v, rho_0v``. ``rho`` is floored at ``rho_min`` so that the force stays
finite in contact; the sum is clipped to ±u_max (reported as saturation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_env import ArgumentTypeError, InvalidArgumentError, Policy, PolicyStep


@dataclass(frozen=True)
class ConsensusAPFParams:
    """Gains of :class:`ConsensusAPFPolicy` (defaults picked from a few runs of the thesis scenarios)."""

    k_p: float = 3.0
    k_d: float = 3.0
    eta: float = 1.0        # obstacle repulsion [m^3/s^2]
    rho_0: float = 1.5      # obstacle influence distance (surface clearance) [m]
    eta_v: float = 0.5      # vehicle repulsion
    rho_0v: float = 0.5     # vehicle influence distance [m]
    rho_min: float = 0.05   # clearance floor of the force [m]

    def __post_init__(self) -> None:
        for name in ("k_p", "k_d", "rho_0", "rho_0v", "rho_min"):
            if not getattr(self, name) > 0:
                raise InvalidArgumentError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("eta", "eta_v"):
            if not getattr(self, name) >= 0:
                raise InvalidArgumentError(f"{name} must be >= 0, got {getattr(self, name)!r}")


class ConsensusAPFPolicy(Policy):
    """Consensus PD formation keeping plus an artificial potential field (see module).

    Parameters
    ----------
    scenario : Scenario
    params : ConsensusAPFParams, optional
    """

    description = "consensus PD on relative errors + artificial potential field"
    batches_rows = True

    def __init__(self, scenario, params: ConsensusAPFParams | None = None) -> None:
        super().__init__(scenario)
        scenario = self.scenario  # a registered ID resolved
        self.params = ConsensusAPFParams() if params is None else params
        if not isinstance(self.params, ConsensusAPFParams):
            raise ArgumentTypeError(f"params must be a ConsensusAPFParams, got {type(params).__name__}")
        f = scenario.formation
        pin = np.zeros(f.n_vehicles)
        pin[f.leader] = scenario.leader_weight
        L = f.laplacian("running") + np.diag(pin)
        self._M = L / np.diag(L)[:, None]          # row i: (sum_j lambda_ij (e_i - e_j) + g_i e_i) / degree

    def _act(self, states):
        s = self.layout.unpack(states)
        e = s["e"]                                                          # (B, N, 2, m)
        P = self.params
        ebar = np.matmul(self._M, e.reshape(e.shape[0], e.shape[1], -1)).reshape(e.shape)
        u_nom = s["a_ref"][:, None, :] - P.k_p * ebar[:, :, 0] - P.k_d * ebar[:, :, 1]
        rv, p = self.scenario.vehicle_radius, s["p"]
        force = np.zeros_like(u_nom)
        active = np.zeros(u_nom.shape[:2], bool)
        if self.layout.k:
            q = p[:, :, None] - s["obs_p"][:, None]                          # (B, N, K, m)
            dist = np.linalg.norm(q, axis=-1)
            rho = dist - s["obs_r"][:, None] - rv
            on = s["obs_present"][:, None] & (rho < P.rho_0)
            force += self._push(q, dist, rho, on, P.eta, P.rho_0, P.rho_min)
            active |= on.any(axis=2)
        q = p[:, :, None] - p[:, None]                                       # (B, N, N, m)
        dist = np.linalg.norm(q, axis=-1)
        rho = dist - 2 * rv
        on = (rho < P.rho_0v) & ~np.eye(p.shape[1], dtype=bool)
        force += self._push(q, dist, rho, on, P.eta_v, P.rho_0v, P.rho_min)
        active |= on.any(axis=2)
        u, saturated = self._saturate(u_nom + force)
        return PolicyStep(u=u, u_nominal=u_nom, safety_active=active, saturated=saturated)

    @staticmethod
    def _push(q, dist, rho, on, eta, rho_0, rho_min):
        """Sum over the last-but-one axis of Khatib's repulsion where ``on``."""
        r = np.maximum(rho, rho_min)
        mag = np.where(on, eta * (1.0 / r - 1.0 / rho_0) / r ** 2, 0.0)
        n_hat = q / np.maximum(dist, 1e-12)[..., None]
        return np.sum(mag[..., None] * n_hat, axis=2)

r"""A control-barrier-function safety filter for double integrators with bounded acceleration.

For a vehicle at ``p`` with velocity ``v`` and an obstacle (or another vehicle) at ``c``
moving at constant velocity, let ``d = p - c``, ``w = v - v_c``, ``n = d/|d|``, the closing
speed ``s = -n^T w`` and the tangential speed ``w_t^2 = |w|^2 - s^2``. The barrier is the
clearance ``h = |d| - D`` with ``D = r + r_v + margin`` for an obstacle (``2 r_v + margin``
for two vehicles); it has relative degree two:

.. math::
    \dot h = -s, \qquad \ddot h = n^T a_{rel} + \frac{w_t^2}{|d|},

``a_rel`` the vehicle's acceleration (the difference of both for two vehicles). The
exponential CBF condition ``ddot h + k_1 dot h + k_0 h >= 0`` (both roots of
``z^2 + k_1 z + k_0`` in the left half plane keeps ``h >= 0`` from a safe start) is linear
in the accelerations:

.. math::
    n^T a_{rel} \ge k_1 s - k_0 h - \frac{w_t^2}{|d|}.

Each step, one QP over every vehicle's acceleration (N m unknowns, solved by OSQP through
qpsolvers) stays as close as possible to the nominal command within the box bounds:

.. math::
    \min_a \tfrac12 |a - a_{nom}|^2
    \quad\text{s.t.}\quad n_j^T a_{rel,j} \ge b_j,\quad |a|_\infty \le u_{max}.

Where the (clipped) nominal command already meets every barrier it is the QP's solution, and
no QP is solved (OSQP would return it to its tolerance). When the bounds cannot meet every
barrier (an obstacle appearing too close) the QP is infeasible; it is then solved again with
slacks ``delta`` on the barriers, and their largest value is reported. Slacks are zero
whenever the barriers can be met. A barrier whose right-hand side is below ``-sqrt(m) u_max``
(or ``-2 sqrt(m) u_max`` for two vehicles) holds for every admissible acceleration and is left
out of the QP.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from formation_env import NASH_NSB_PRESETS, ArgumentTypeError, InvalidArgumentError, NashNSBBCPolicy, Policy, PolicyStep


@dataclass(frozen=True)
class CBFParams:
    """Parameters of :class:`CBFSafetyFilter`."""

    k0: float = 1.0              # [1/s^2] } ddot h + k1 dot h + k0 h >= 0: a double root at -1/s,
    k1: float = 2.0              # [1/s]   } like a critically damped spring
    margin: float = 0.1          # [m] beyond r + r_v for obstacles
    vehicle_margin: float = 0.1  # [m] beyond 2 r_v between vehicles
    slack_weight: float = 1e6     # of the squared slacks, when the barriers cannot all be met

    def __post_init__(self) -> None:
        for name in ("k0", "k1", "slack_weight"):
            if not getattr(self, name) > 0:
                raise InvalidArgumentError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("margin", "vehicle_margin"):
            if not getattr(self, name) >= 0:
                raise InvalidArgumentError(f"{name} must be >= 0, got {getattr(self, name)!r}")


def _solver():
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - the extra is missing
        raise ImportError("the CBF filter needs qpsolvers and osqp: bash scripts/setup.sh baselines "
                          "(pip install -c constraints.txt -e '.[baselines]')") from None
    if "osqp" not in qpsolvers.available_solvers:  # pragma: no cover
        raise ImportError("the CBF filter needs the OSQP solver: bash scripts/setup.sh baselines")
    return qpsolvers


class CBFSafetyFilter:
    """The QP filter of the module docstring, for one scenario.

    Parameters
    ----------
    scenario : Scenario
    params : CBFParams, optional
    """

    def __init__(self, scenario, params: CBFParams | None = None) -> None:
        self.scenario = scenario
        self.params = CBFParams() if params is None else params
        if not isinstance(self.params, CBFParams):
            raise ArgumentTypeError(f"params must be a CBFParams, got {type(params).__name__}")
        self._qp = _solver()
        #: largest slack of the last call, per batch row (0 when every barrier was met)
        self.last_slack = np.zeros(0)

    def barriers(self, p, v, obs_p, obs_v, obs_r, obs_present) -> list[tuple]:
        """The barriers of one state that can bind: ``(i, j, n, b)`` meaning ``n^T a_rel >= b``.

        ``j >= 0``: vehicle i against obstacle j (``a_rel = a_i``); ``j < 0``: against vehicle
        ``-j - 1`` (``a_rel = a_i - a_j``).
        """
        i, j, n, b = self._barrier_arrays(p, v, obs_p, obs_v, obs_r, obs_present)
        return [(int(i[r]), int(j[r]), n[r], float(b[r])) for r in range(len(b))]

    def _barrier_arrays(self, p, v, obs_p, obs_v, obs_r, obs_present):
        """:meth:`barriers` as arrays ``i, j (nc,), n (nc, m), b (nc,)``: every obstacle of every
        vehicle (vehicle-major), then every pair of vehicles ``i < j``."""
        P, sc = self.params, self.scenario
        rv, (N, m) = sc.vehicle_radius, p.shape
        vi, ob = np.nonzero(np.broadcast_to(np.asarray(obs_present, bool), (N, obs_p.shape[0])))
        pi, pj = np.triu_indices(N, 1)
        d = np.concatenate([p[vi] - obs_p[ob], p[pi] - p[pj]])
        w = np.concatenate([v[vi] - obs_v[ob], v[pi] - v[pj]])
        D = np.concatenate([obs_r[ob] + rv + P.margin, np.full(pi.size, 2 * rv + P.vehicle_margin)])
        reach = np.concatenate([np.ones(vi.size), np.full(pi.size, 2.0)])
        dist = np.sqrt(np.sum(d * d, axis=1))
        n = d / np.maximum(dist, 1e-12)[:, None]
        closing = -np.sum(n * w, axis=1)
        wt2 = np.maximum(np.sum(w * w, axis=1) - closing ** 2, 0.0)
        b = P.k1 * closing - P.k0 * (dist - D) - wt2 / np.maximum(dist, 1e-12)
        keep = b > -reach * np.sqrt(m) * sc.u_max          # otherwise no admissible acceleration violates it
        i = np.concatenate([vi, pi])[keep]
        j = np.concatenate([ob, -pj - 1])[keep]
        return i, j, n[keep], b[keep]

    def filter(self, p, v, obs_p, obs_v, obs_r, obs_present, u_nom) -> tuple[np.ndarray, float]:
        """Safe accelerations (N, m) of one state and the largest slack used."""
        sc = self.scenario
        lim = sc.u_max
        N, m = u_nom.shape
        a_nom = np.clip(u_nom, -lim, lim)
        i, j, n, b = self._barrier_arrays(p, v, obs_p, obs_v, obs_r, obs_present)
        nc, nv = b.size, N * m
        G = np.zeros((nc, nv))                    # n^T a_rel >= b  as  G a <= h
        cols = i[:, None] * m + np.arange(m)
        np.put_along_axis(G, cols, -n, axis=1)
        pair = j < 0                              # another vehicle: a_rel = a_i - a_j
        k = -j[pair] - 1
        G[np.flatnonzero(pair)[:, None], k[:, None] * m + np.arange(m)] = n[pair]
        h = -b
        if not nc or np.all(G @ a_nom.ravel() <= h):
            # the nominal meets every barrier: it is the QP's solution (OSQP would return it to 1e-9)
            return a_nom, 0.0
        x = self._solve(sp.identity(nv, format="csc"), -a_nom.ravel(), G, h, np.full(nv, lim))
        if x is not None:
            return np.clip(x.reshape(N, m), -lim, lim), 0.0
        # the bounds cannot meet every barrier: the same QP with slacks delta >= 0 on the barriers
        Pm = sp.diags(np.r_[np.ones(nv), np.full(nc, self.params.slack_weight)], format="csc")
        x = self._solve(Pm, np.r_[-a_nom.ravel(), np.zeros(nc)], np.hstack([G, -np.eye(nc)]), h,
                        np.r_[np.full(nv, lim), np.full(nc, np.inf)], np.r_[np.full(nv, -lim), np.zeros(nc)])
        if x is None:
            raise RuntimeError(f"OSQP found no solution of the CBF QP with slacks ({nc} barriers, {nv} accelerations)")
        return np.clip(x[:nv].reshape(N, m), -lim, lim), float(max(x[nv:].max(), 0.0))

    def _solve(self, P, q, G, h, ub, lb=None):
        """OSQP through qpsolvers; None when the problem is infeasible."""
        with warnings.catch_warnings():  # osqp 1.x asks callers (here qpsolvers) to pass raise_error
            warnings.filterwarnings("ignore", "The default value of raise_error", PendingDeprecationWarning)
            x = self._qp.solve_qp(P, q, sp.csc_matrix(G), h, lb=-ub if lb is None else lb, ub=ub, solver="osqp",
                                  eps_abs=1e-9, eps_rel=1e-9, max_iter=20000, verbose=False)
        # the solver meets the constraints to its tolerance; clipping to the box removes that residue
        return x if x is not None and np.all(np.isfinite(x)) else None


class NashCBFPolicy(Policy):
    """The Nash formation command (no NSB layer) behind :class:`CBFSafetyFilter`.

    Parameters
    ----------
    scenario : Scenario
    params : CBFParams, optional
    """

    description = "Nash command behind a CBF-QP safety filter (OSQP)"
    batches_rows = True

    def __init__(self, scenario, params: CBFParams | None = None) -> None:
        super().__init__(scenario)
        self.nominal = NashNSBBCPolicy(self.scenario, params=NASH_NSB_PRESETS["nash"])
        self.safety = CBFSafetyFilter(self.scenario, params)

    def reset(self) -> None:
        self.nominal.reset()

    def safety_radius(self, obs_r):
        """The barrier's distance ``r + r_v + margin`` from an obstacle's centre."""
        return np.asarray(obs_r) + self.scenario.vehicle_radius + self.safety.params.margin

    def _act(self, states):
        s = self.layout.unpack(states)
        u_nom = self.nominal.act(states).u
        u = np.empty_like(u_nom)
        slack = np.zeros(len(states))
        for b in range(len(states)):
            u[b], slack[b] = self.safety.filter(s["p"][b], s["v"][b], s["obs_p"][b], s["obs_v"][b],
                                                s["obs_r"][b], s["obs_present"][b], u_nom[b])
        self.safety.last_slack = slack
        modified = np.abs(u - u_nom).max(axis=-1) > 1e-6
        saturated = np.abs(u).max(axis=-1) >= self.scenario.u_max
        return PolicyStep(u=u, u_nominal=u_nom, safety_active=modified, saturated=saturated)

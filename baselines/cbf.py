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

Each step, one QP over every vehicle's acceleration (N m unknowns) stays as close as possible
to the nominal command within the box bounds:

.. math::
    \min_a \tfrac12 |a - a_{nom}|^2
    \quad\text{s.t.}\quad n_j^T a_{rel,j} \ge b_j,\quad |a|_\infty \le u_{max}.

It is a Euclidean projection onto a polytope, small and dense, so it is solved exactly by
DAQP's dual active-set method (the active constraints hold to rounding, the others to
``primal_tol``). Where the (clipped) nominal command already meets every barrier it is the
QP's solution, and no QP is solved. The barriers and that test run on the whole batch at once;
only the rows where a barrier binds reach the solver. When the bounds cannot meet every
barrier (an obstacle appearing too close) the QP is infeasible; it is then solved again with
slacks ``delta`` on the barriers, and their largest value is reported. Slacks are zero
whenever the barriers can be met. A barrier whose right-hand side is below ``-sqrt(m) u_max``
(or ``-2 sqrt(m) u_max`` for two vehicles) holds for every admissible acceleration and is left
out of the QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_env import NASH_NSB_PRESETS, ArgumentTypeError, InvalidArgumentError, NashNSBBCPolicy, Policy, PolicyStep

#: DAQP's exit flags: 1 optimal, 2 optimal within the soft constraints, -1 infeasible
_OPTIMAL, _SOFT_OPTIMAL, _INFEASIBLE = 1, 2, -1
_PRIMAL_TOL = 1e-9   # [m/s^2] how far an inactive barrier may be missed; the active ones hold to rounding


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
        import daqp
    except ImportError:  # pragma: no cover - the extra is missing
        raise ImportError("the CBF filter needs the DAQP solver: bash scripts/setup.sh baselines "
                          "(pip install -c constraints.txt -e '.[baselines]')") from None
    return daqp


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
        self._daqp = _solver()
        #: largest slack of the last call, per batch row (0 when every barrier was met)
        self.last_slack = np.zeros(0)
        self._index_sets = {}

    def _indices(self, N: int, K: int):
        """The barriers' index arrays for N vehicles and K obstacle slots, built once per (N, K):
        vehicle and obstacle of each vehicle-obstacle barrier, the pairs ``i < j``, each barrier's
        number of accelerations it involves, and the ``i, j`` that :meth:`_candidates` returns."""
        if (N, K) not in self._index_sets:
            vi, ob = np.repeat(np.arange(N), K), np.tile(np.arange(K), N)
            pi, pj = np.triu_indices(N, 1)
            reach = np.concatenate([np.ones(vi.size), np.full(pi.size, 2.0)])
            sets = (vi, ob, pi, pj, reach, np.concatenate([vi, pi]), np.concatenate([ob, -pj - 1]))
            for a in sets:
                a.flags.writeable = False          # shared by every call: nobody may change them
            self._index_sets[N, K] = sets
        return self._index_sets[N, K]

    def barriers(self, p, v, obs_p, obs_v, obs_r, obs_present) -> list[tuple]:
        """The barriers of one state that can bind: ``(i, j, n, b)`` meaning ``n^T a_rel >= b``.

        ``j >= 0``: vehicle i against obstacle j (``a_rel = a_i``); ``j < 0``: against vehicle
        ``-j - 1`` (``a_rel = a_i - a_j``).
        """
        i, j, n, b = self._barrier_arrays(p, v, obs_p, obs_v, obs_r, obs_present)
        return [(int(i[r]), int(j[r]), n[r], float(b[r])) for r in range(len(b))]

    def _barrier_arrays(self, p, v, obs_p, obs_v, obs_r, obs_present):
        """:meth:`barriers` as arrays ``i, j (nc,), n (nc, m), b (nc,)``."""
        i, j, n, b, keep = self._candidates(*(np.asarray(x)[None] for x in (p, v, obs_p, obs_v, obs_r, obs_present)))
        return i[keep[0]], j[keep[0]], n[0, keep[0]], b[0, keep[0]]

    def _candidates(self, p, v, obs_p, obs_v, obs_r, obs_present):
        """Every barrier of B states: ``i, j (nc,)``, ``n (B, nc, m)``, ``b (B, nc)`` and which
        can bind, ``keep (B, nc)``. The order is every obstacle of every vehicle (vehicle-major),
        then every pair of vehicles ``i < j``."""
        P, sc = self.params, self.scenario
        rv, (B, N, m), K = sc.vehicle_radius, p.shape, obs_p.shape[1]
        vi, ob, pi, pj, reach, i_all, j_all = self._indices(N, K)
        d = np.concatenate([p[:, vi] - obs_p[:, ob], p[:, pi] - p[:, pj]], axis=1)
        w = np.concatenate([v[:, vi] - obs_v[:, ob], v[:, pi] - v[:, pj]], axis=1)
        D = np.concatenate([obs_r[:, ob] + rv + P.margin, np.full((B, pi.size), 2 * rv + P.vehicle_margin)], axis=1)
        dist = np.sqrt(np.sum(d * d, axis=-1))
        n = d / np.maximum(dist, 1e-12)[..., None]
        closing = -np.sum(n * w, axis=-1)
        wt2 = np.maximum(np.sum(w * w, axis=-1) - closing ** 2, 0.0)
        b = P.k1 * closing - P.k0 * (dist - D) - wt2 / np.maximum(dist, 1e-12)
        present = np.asarray(obs_present, bool)
        present = np.broadcast_to(present[:, None] if present.ndim == 2 else present, (B, N, K)).reshape(B, N * K)
        keep = np.concatenate([present, np.ones((B, pi.size), bool)], axis=1)
        keep &= b > -reach * np.sqrt(m) * sc.u_max      # otherwise no admissible acceleration violates it
        return i_all, j_all, n, b, keep

    def filter(self, p, v, obs_p, obs_v, obs_r, obs_present, u_nom) -> tuple[np.ndarray, float]:
        """Safe accelerations (N, m) of one state and the largest slack used."""
        u, slack = self.filter_rows(*(np.asarray(x)[None] for x in (p, v, obs_p, obs_v, obs_r, obs_present, u_nom)))
        return u[0], float(slack[0])

    def filter_rows(self, p, v, obs_p, obs_v, obs_r, obs_present, u_nom) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`filter` for B states at once: accelerations (B, N, m) and slacks (B,).

        A row's result is the same whatever else is in the batch: the barriers are the same
        per-row arithmetic, and each row that needs a QP gets its own.
        """
        lim = self.scenario.u_max
        a_nom = np.clip(u_nom, -lim, lim)
        i, j, n, b, keep = self._candidates(p, v, obs_p, obs_v, obs_r, obs_present)
        pair = j < 0
        a_other = np.where(pair[:, None], a_nom[:, np.where(pair, -j - 1, 0)], 0.0)
        met = np.sum(n * (a_nom[:, i] - a_other), axis=-1) >= b
        u, slack = a_nom.copy(), np.zeros(len(a_nom))
        # where the nominal meets every barrier it is the QP's solution: no QP there
        for r in np.flatnonzero(np.any(keep & ~met, axis=1)):
            k = keep[r]
            u[r], slack[r] = self._project(i[k], j[k], n[r, k], b[r, k], a_nom[r])
        return u, slack

    def _project(self, i, j, n, b, a_nom) -> tuple[np.ndarray, float]:
        """The QP of one state, with slacks if the bounds cannot meet every barrier."""
        (N, m), lim = a_nom.shape, self.scenario.u_max
        nc, nv = b.size, N * m
        A = np.zeros((nc, nv))                    # n^T a_rel >= b, a row of A a >= b
        rows = np.arange(nc)[:, None]
        A[rows, i[:, None] * m + np.arange(m)] = n
        pair = np.flatnonzero(j < 0)              # another vehicle: a_rel = a_i - a_j
        A[pair[:, None], (-j[pair] - 1)[:, None] * m + np.arange(m)] = -n[pair]
        box = np.full(nv, lim)
        x, flag = self._solve(np.ones(nv), -a_nom.ravel(), A, b, box)
        if flag in (_OPTIMAL, _SOFT_OPTIMAL):
            return np.clip(x.reshape(N, m), -lim, lim), 0.0
        if flag != _INFEASIBLE:
            raise RuntimeError(f"DAQP failed on the CBF QP (exit flag {flag}; {nc} barriers, {nv} accelerations)")
        # the bounds cannot meet every barrier: the same QP with slacks delta >= 0 on them
        x, flag = self._solve(np.r_[np.ones(nv), np.full(nc, self.params.slack_weight)],
                              np.r_[-a_nom.ravel(), np.zeros(nc)], np.hstack([A, np.eye(nc)]), b,
                              np.r_[box, np.full(nc, np.inf)], np.r_[-box, np.zeros(nc)])
        if flag not in (_OPTIMAL, _SOFT_OPTIMAL):
            raise RuntimeError(f"DAQP found no solution of the CBF QP with slacks (exit flag {flag}; "
                               f"{nc} barriers, {nv} accelerations)")
        return np.clip(x[:nv].reshape(N, m), -lim, lim), float(max(x[nv:].max(), 0.0))

    def _solve(self, hess_diag, f, A, b, ub, lb=None):
        """``min 1/2 x^T diag(hess_diag) x + f^T x`` s.t. ``A x >= b``, ``lb <= x <= ub`` (default
        ``lb = -ub``) by DAQP: the solution and DAQP's exit flag."""
        lb = -ub if lb is None else lb
        x, _, flag, _ = self._daqp.solve(np.diag(hess_diag), f, np.ascontiguousarray(A),
                                         np.r_[ub, np.full(b.size, np.inf)], np.r_[lb, b],
                                         np.zeros(ub.size + b.size, dtype=np.int32), primal_tol=_PRIMAL_TOL)
        return x, flag


class NashCBFPolicy(Policy):
    """The Nash formation command (no NSB layer) behind :class:`CBFSafetyFilter`.

    Parameters
    ----------
    scenario : Scenario
    params : CBFParams, optional
    """

    description = "Nash command behind a CBF-QP safety filter (DAQP)"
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
        u, slack = self.safety.filter_rows(s["p"], s["v"], s["obs_p"], s["obs_v"], s["obs_r"], s["obs_present"], u_nom)
        self.safety.last_slack = slack
        modified = np.abs(u - u_nom).max(axis=-1) > 1e-6
        saturated = np.abs(u).max(axis=-1) >= self.scenario.u_max
        return PolicyStep(u=u, u_nominal=u_nom, safety_active=modified, saturated=saturated)

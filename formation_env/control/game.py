r"""The finite-horizon open-loop Nash LQ formation game (thesis eqs. 12-26).

Error coordinates ``e = z - z_d`` with ``z = [p_0, v_0, p_1, v_1, ...]``. Player i minimises

.. math::
    J_i = e(T)^T H_{if} e(T) + \int_0^T e^T G_i e + u_i^T R_{ii} u_i \, dt,
    \qquad \dot e = A e + \sum_j B_j u_j,

with ``G_i = (Inc W_i Inc^T) (x) I_2m`` (W_i = diag of the running weights of the edges
incident to i, zero elsewhere), ``H_if`` likewise with the terminal weights, and the leader's
tracking term ``g I_2m`` (``h I_2m``) added to its own diagonal block. The open-loop Nash
equilibrium is ``u_i = -R_ii^{-1} B_i^T H_i(t) e(t)`` where the coupled asymmetric Riccati
equations (thesis eq. 22)

.. math::
    \dot H_i = -H_i A - A^T H_i - G_i + H_i \sum_j S_j H_j, \quad H_i(T) = H_{if},
    \quad S_j = B_j R_{jj}^{-1} B_j^T,

are integrated backwards from T. Applied in receding horizon with a fixed T, every re-solve
gives the same ``H_i(0)``, so the controller is the constant gain ``u = -K e``.

The spatial axes decouple: every weight is ``X (x) I_m`` after ordering the state by axis,
so the game is solved once on the per-axis state ``[p_0, v_0, ..., p_{N-1}, v_{N-1}]`` (size
2N) and the full matrices are ``X (x) I_m``. The closed form via ``F(T)`` (thesis Sec. 6.1)
is badly conditioned and serves only as a cross-check on short horizons.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.integrate
import scipy.linalg

from .._validate import positive
from ..errors import InvalidArgumentError, NoEquilibriumError
from ..sim.dynamics import zoh_matrices
from ..sim.formation import Formation

#: |H| above this (relative to |H_f|) is taken as a finite escape of the Riccati solution.
ESCAPE_FACTOR = 1e8


# ----------------------------------------------------------------- generic LQ game routes
def riccati_rhs_dense(H: np.ndarray, A: np.ndarray, S: np.ndarray, G: np.ndarray) -> np.ndarray:
    """dH_i/dt of eq. 22 for dense stacks ``H, S, G`` of shape (N, n, n)."""
    P = np.einsum("jab,jbc->ac", S, H)
    return -H @ A - A.T @ H - G + H @ P


def integrate_riccati(rhs, Hf: np.ndarray, T: float, *, rtol: float = 1e-10, atol: float = 1e-10,
                      dense_output: bool = False, extra0: np.ndarray | None = None):
    """Integrate ``dH/dt = rhs(H)`` backwards from ``H(T) = Hf`` to ``t = 0``.

    Integrates in reversed time ``s = T - t``. ``extra0`` (optional, shape (n, n)) is the
    initial value of ``E`` with ``dE/ds = -(A_cl) E`` supplied by ``rhs`` returning a pair;
    used to obtain ``F(T) = E(T)`` along the way.

    Returns
    -------
    H0 : ndarray (N, n, n)
    E : ndarray (n, n) or None
    sol : scipy OdeResult (dense in s if ``dense_output``)

    Raises
    ------
    NoEquilibriumError
        If the solution escapes (|H| grows past ``ESCAPE_FACTOR`` times its terminal size)
        or the integrator cannot proceed: the equilibrium does not exist on [0, T].
    """
    shape = Hf.shape
    size_h = Hf.size
    limit = ESCAPE_FACTOR * (1.0 + np.abs(Hf).max())

    def f(_s, y):
        H = y[:size_h].reshape(shape)
        if extra0 is None:
            return -rhs(H).ravel()
        dH, dE = rhs(H, y[size_h:].reshape(extra0.shape))
        return np.concatenate([-dH.ravel(), dE.ravel()])

    def escape(_s, y):
        return limit - np.abs(y[:size_h]).max()

    escape.terminal = True
    y0 = Hf.ravel() if extra0 is None else np.concatenate([Hf.ravel(), extra0.ravel()])
    sol = scipy.integrate.solve_ivp(f, (0.0, T), y0, method="DOP853", rtol=rtol, atol=atol,
                                    events=escape, dense_output=dense_output)
    if sol.status != 0 or sol.t[-1] < T:
        t_escape = T - sol.t[-1]
        raise NoEquilibriumError(
            f"the coupled Riccati solution escapes in finite time at t = {t_escape:.4g} s "
            f"inside the horizon [0, {T:g}] s: the open-loop Nash equilibrium does not "
            f"exist for this horizon; choose a shorter horizon"
        )
    y = sol.y[:, -1]
    H0 = y[:size_h].reshape(shape)
    E = None if extra0 is None else y[size_h:].reshape(extra0.shape)
    return H0, E, sol


def hamiltonian(A: np.ndarray, S: np.ndarray, G: np.ndarray) -> np.ndarray:
    """The thesis's matrix M of ``y' = M y``, ``y = [e; psi_1; ...; psi_N]`` (Sec. 6.1)."""
    N, n, _ = S.shape
    M = np.zeros(((N + 1) * n,) * 2)
    M[:n, :n] = A
    for i in range(N):
        blk = slice((i + 1) * n, (i + 2) * n)
        M[:n, blk] = -S[i]
        M[blk, :n] = -G[i]
        M[blk, blk] = -A.T
    return M


def closed_form_solution(A, S, G, Hf, T: float) -> tuple[np.ndarray, np.ndarray]:
    """``H_i(0)`` by the closed form, and ``F(T)``.

    ``F(T) = [I 0 ... 0] e^{-MT} [I; H_1f; ...; H_Nf]`` and ``H_i(0) = W_i F(T)^{-1}`` with
    ``W_i`` the (i+1)-th block row of ``e^{-MT} [I; H_f]``. Badly conditioned for long T.
    """
    N, n, _ = S.shape
    Phi = scipy.linalg.expm(-hamiltonian(A, S, G) * T)
    stacked = np.vstack([np.eye(n)] + [Hf[i] for i in range(N)])
    W = Phi @ stacked
    F = W[:n]
    H0 = np.stack([np.linalg.solve(F.T, W[(i + 1) * n:(i + 2) * n].T).T for i in range(N)])
    return H0, F


def open_loop_equilibrium(A, S, G, H0, e0, times) -> tuple[np.ndarray, np.ndarray]:
    """The open-loop equilibrium trajectory from ``e(0) = e0``.

    Returns ``e(t)`` (len(times), n) and the co-states ``psi_i(t)`` (len(times), N, n) of the
    linear Hamiltonian system started at ``psi_i(0) = H_i(0) e0``. Player i's input is
    ``u_i = -R_ii^{-1} B_i^T psi_i``.
    """
    N, n, _ = S.shape
    M = hamiltonian(A, S, G)
    y0 = np.concatenate([e0] + [H0[i] @ e0 for i in range(N)])
    ys = np.stack([scipy.linalg.expm(M * t) @ y0 for t in times])
    return ys[:, :n], ys[:, n:].reshape(len(times), N, n)


# ----------------------------------------------------------------- the formation game
@dataclass(frozen=True)
class GameSolution:
    """What the solver returns for one formation game (per-axis matrices).

    Attributes
    ----------
    H0 : ndarray (N, 2N, 2N)
        ``H_i(0)`` of every player on the per-axis state; the full matrix is ``H0[i] (x) I_m``.
    gain_axis : ndarray (N, 2N)
        Per-axis gain: ``u_i[a] = -gain_axis[i] @ e[axis a]``.
    cond_F : float
        Condition number of ``F(T)`` (large for long horizons; not a reason to refuse).
    """

    H0: np.ndarray
    gain_axis: np.ndarray
    cond_F: float


class FormationGame:
    """The thesis's N-player formation game on one formation.

    Parameters
    ----------
    formation : Formation
    horizon : float
        T [s] (thesis: 10).
    leader_weight, leader_terminal_weight : float
        g and h of the leader's tracking term ``g I_2m`` / ``h I_2m`` (thesis: 5, 5).
    control_weight : float or sequence of float
        ``R_ii = r_i I_m`` (thesis: 1). One value for all, or one per vehicle.
    """

    def __init__(self, formation: Formation, horizon: float = 10.0, *, leader_weight: float = 5.0,
                 leader_terminal_weight: float = 5.0, control_weight=1.0) -> None:
        if not isinstance(formation, Formation):
            raise TypeError(f"formation must be a Formation, got {type(formation).__name__}")
        self.formation = formation
        self.horizon = positive("horizon", horizon)
        self.leader_weight = positive("leader_weight", leader_weight, allow_zero=True)
        self.leader_terminal_weight = positive("leader_terminal_weight", leader_terminal_weight,
                                               allow_zero=True)
        N = formation.n_vehicles
        r = np.broadcast_to(np.asarray(control_weight, dtype=float), (N,)) if np.ndim(
            control_weight) == 0 else np.asarray(control_weight, dtype=float)
        if r.shape != (N,):
            raise InvalidArgumentError(f"control_weight must be a scalar or have {N} entries, "
                                       f"got shape {r.shape}")
        self.control_weight = tuple(positive(f"control_weight[{i}]", x) for i, x in enumerate(r))
        if N == 1 and self.leader_weight == 0 and self.leader_terminal_weight == 0:
            raise InvalidArgumentError("a lone vehicle needs a positive leader tracking weight")

    # per-axis matrices ------------------------------------------------------
    @property
    def n_players(self) -> int:
        return self.formation.n_vehicles

    def axis_matrices(self) -> tuple[np.ndarray, ...]:
        """``(A, B, S, G, Hf)`` on the per-axis state of size n = 2N.

        ``B`` is (N, n): row i is ``B_i^T``. ``S, G, Hf`` are (N, n, n).
        """
        f = self.formation
        N, n = f.n_vehicles, 2 * f.n_vehicles
        A = np.kron(np.eye(N), np.array([[0.0, 1.0], [0.0, 0.0]]))
        B = np.zeros((N, n))
        B[np.arange(N), 2 * np.arange(N) + 1] = 1.0
        S = np.einsum("ia,ib->iab", B, B) / np.array(self.control_weight)[:, None, None]
        inc = f.incidence
        G = np.zeros((N, n, n))
        Hf = np.zeros((N, n, n))
        for i in range(N):
            touch = (inc[i] != 0).astype(float)
            G[i] = np.kron(inc @ np.diag(touch * f.running_weights) @ inc.T, np.eye(2))
            Hf[i] = np.kron(inc @ np.diag(touch * f.terminal_weights) @ inc.T, np.eye(2))
        ld = slice(2 * f.leader, 2 * f.leader + 2)
        G[f.leader, ld, ld] += self.leader_weight * np.eye(2)
        Hf[f.leader, ld, ld] += self.leader_terminal_weight * np.eye(2)
        return A, B, S, G, Hf

    def full_matrices(self) -> tuple[np.ndarray, ...]:
        """``(A, B, S, G, Hf)`` on the full state z of size 2Nm (for checks and users).

        ``B`` is (N, 2Nm, m): ``B[i]`` is the thesis's ``B_i = eps_i (x) b``.
        """
        m = self.formation.dim
        A, B, S, G, Hf = self.axis_matrices()
        Im = np.eye(m)
        Bf = np.stack([np.kron(B[i][:, None], Im) for i in range(len(B))])
        return (np.kron(A, Im), Bf, np.stack([np.kron(x, Im) for x in S]),
                np.stack([np.kron(x, Im) for x in G]), np.stack([np.kron(x, Im) for x in Hf]))

    # solver -----------------------------------------------------------------
    @functools.cached_property
    def _axis(self) -> tuple[np.ndarray, ...]:
        return self.axis_matrices()

    @functools.cached_property
    def _rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Which rows of each H_i can be non-zero, and where H_i's own velocity row sits.

        Only the block rows of player i and its neighbours (thesis Sec. 5.4; eq. 22 keeps
        the others zero). Per player the per-axis rows of those vehicles, padded in pairs
        to the largest count with the index n of an always-zero row.
        """
        f = self.formation
        N, n = f.n_vehicles, 2 * f.n_vehicles
        blocks = [sorted({i, *f.neighbours(i)}) for i in range(N)]
        R = 2 * max(len(b) for b in blocks)
        idx = np.full((N, R), n)
        own = np.zeros(N, dtype=int)
        for i, b in enumerate(blocks):
            rows = [r for j in b for r in (2 * j, 2 * j + 1)]
            idx[i, :len(rows)] = rows
            own[i] = rows.index(2 * i + 1)
        return idx, own

    def compress(self, H: np.ndarray) -> np.ndarray:
        """(N, 2N, 2N) stack -> (N, R, 2N): only the rows that can be non-zero."""
        idx, _ = self._rows
        padded = np.concatenate([H, np.zeros((H.shape[0], 1, H.shape[2]))], axis=1)
        return np.take_along_axis(padded, idx[:, :, None], axis=1)

    def expand(self, Hc: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`compress` (the other rows are zero)."""
        idx, _ = self._rows
        N, n = Hc.shape[0], Hc.shape[2]
        H = np.zeros((N, n + 1, n))
        np.put_along_axis(H, idx[:, :, None], Hc, axis=1)
        return H[:, :n]

    @functools.cached_property
    def _G_compressed(self) -> np.ndarray:
        return self.compress(self._axis[3])

    def riccati_rhs(self, Hc: np.ndarray, E: np.ndarray | None = None):
        """Structured eq. 22 on the compressed per-axis stacks of :meth:`compress`.

        ``H A`` moves position columns to velocity columns, ``A^T H`` position rows to
        velocity rows (rows come in [position, velocity] pairs), and ``sum_j S_j H_j`` only
        gathers the own velocity row of each ``H_j``: with R rows kept per player a
        right-hand side costs ``N * R * N * 2N`` multiply-adds (``3 N (2N)^3`` for the dense
        products of :func:`riccati_rhs_dense`). With ``E`` given, also returns ``dE/ds`` of
        the transition matrix whose value at s = T is F(T).
        """
        _, own = self._rows
        rinv = 1.0 / np.array(self.control_weight)
        HA = np.zeros_like(Hc)
        HA[:, :, 1::2] = Hc[:, :, 0::2]
        AtH = np.zeros_like(Hc)
        AtH[:, 1::2, :] = Hc[:, 0::2, :]
        Pv = Hc[np.arange(Hc.shape[0]), own, :] * rinv[:, None]  # (N, n): non-zero rows of P
        dH = -HA - AtH - self._G_compressed + Hc[:, :, 1::2] @ Pv
        if E is None:
            return dH
        # closed loop A_cl = A - P; along reversed time dE/ds = -A_cl E  ->  E(T) = F(T)
        AE = np.zeros_like(E)
        AE[0::2] = E[1::2]
        PE = np.zeros_like(E)
        PE[1::2] = Pv @ E
        return dH, -(AE - PE)

    def solve(self, *, use_cache: bool = True) -> GameSolution:
        """Integrate the coupled Riccati equations; cached per game parameters.

        ``use_cache=False`` solves again (for timing); the cache is keyed by the formation
        and the weights, so equal games built separately share one solution.

        Raises
        ------
        NoEquilibriumError
            If the solution escapes in finite time inside [0, T].
        """
        return _solve_cached(self._key()) if use_cache else self._solve_uncached()

    def _key(self):
        return (self.formation, self.horizon, self.leader_weight, self.leader_terminal_weight,
                self.control_weight)

    def _solve_uncached(self) -> GameSolution:
        Hf = self._axis[4]
        H0c, F, _ = integrate_riccati(self.riccati_rhs, self.compress(Hf), self.horizon, extra0=np.eye(Hf.shape[1]))
        H0 = self.expand(H0c)
        N = self.n_players
        gain = H0[np.arange(N), 2 * np.arange(N) + 1, :] / np.array(self.control_weight)[:, None]
        return GameSolution(H0=H0, gain_axis=gain, cond_F=float(np.linalg.cond(F)))

    def closed_form(self) -> tuple[np.ndarray, np.ndarray]:
        """``(H0, F(T))`` per axis by the closed form (cross-check; short horizons only)."""
        A, _, S, G, Hf = self.axis_matrices()
        return closed_form_solution(A, S, G, Hf, self.horizon)

    # analysis ---------------------------------------------------------------
    def gain(self) -> np.ndarray:
        """Full receding-horizon gain K, shape (N m, 2 N m): ``u = u_ref - K (z - z_d)``."""
        return np.kron(self.solve().gain_axis, np.eye(self.formation.dim))

    def closed_loop_eigenvalues(self, dt: float | None = None) -> np.ndarray:
        """Eigenvalues of ``A - B K`` (``dt=None``) or of the sampled ZOH loop with step dt.

        Each eigenvalue has multiplicity m in the full system (the axes decouple).
        """
        A, B, _, _, _ = self.axis_matrices()
        K = self.solve().gain_axis
        if dt is None:
            return np.linalg.eigvals(A - B.T @ K)
        Phi, Gam = zoh_matrices(positive("dt", dt))
        N = self.n_players
        Ad = np.kron(np.eye(N), Phi) - np.kron(np.eye(N), Gam) @ K
        return np.linalg.eigvals(Ad)

    def stability(self, dt: float) -> dict:
        """Continuous and sampled stability margins of the receding-horizon loop."""
        cont = self.closed_loop_eigenvalues()
        disc = self.closed_loop_eigenvalues(dt)
        return {
            "max_real_part": float(cont.real.max()),
            "continuous_stable": bool(cont.real.max() < 0),
            "spectral_radius": float(np.abs(disc).max()),
            "sampled_stable": bool(np.abs(disc).max() < 1),
        }

    def non_neighbour_gain(self) -> dict:
        """How much of each vehicle's gain falls on vehicles that are not its neighbours.

        Returns per-vehicle energy shares ``sum_{j not in N_i u {i}} |K_ij|^2 / sum_j |K_ij|^2``
        and the largest non-neighbour entry against the largest entry. The thesis calls the
        law distributed; it is not (the own block row of H_i has non-neighbour columns).
        """
        K = self.solve().gain_axis
        N = self.n_players
        blocks = K.reshape(N, N, 2)
        local = self.formation.adjacency | np.eye(N, dtype=bool)
        energy = (blocks ** 2).sum(axis=2)
        share = (energy * ~local).sum(axis=1) / energy.sum(axis=1)
        far = np.abs(blocks)[~local]
        return {
            "share": share,
            "max_share": float(share.max()),
            "max_entry": float(np.abs(K).max()),
            "max_non_neighbour_entry": float(far.max()) if far.size else 0.0,
        }


@functools.lru_cache(maxsize=64)
def _solve_cached(key) -> GameSolution:
    formation, T, g, h, r = key
    game = FormationGame(formation, T, leader_weight=g, leader_terminal_weight=h, control_weight=r)
    sol = game._solve_uncached()
    for arr in (sol.H0, sol.gain_axis):
        arr.setflags(write=False)
    return sol

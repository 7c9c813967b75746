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
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.integrate
import scipy.linalg

from .._validate import integer, positive
from ..errors import ArgumentTypeError, InvalidArgumentError, NoEquilibriumError
from ..sim.dynamics import zoh_matrices
from ..sim.formation import Formation

#: |H| above this (relative to |H_f|) is taken as a finite escape of the Riccati solution.
ESCAPE_FACTOR = 1e8
#: max|dH/ds| below this times max|H|: the Riccati solution has settled (see integrate_riccati)
STEADY_TOL = 1e-10
#: right-hand sides one integration may take (a guard against hangs)
MAX_EVALS = 400_000
#: right-hand sides the explicit route of FormationGame may take before the exact-step route
#: takes over (the thesis-like games need about 500, from 10 to 105 vehicles)
EXPLICIT_EVALS = 10_000
#: exact steps span this many time constants of the fastest Hamiltonian mode (cond F <= e^(2 x this))
EXACT_STEP_REACH = 5.0
#: exact steps riccati_by_exact_steps may take (a guard against hangs that counts steps, not seconds,
#: so that whether a game solves does not depend on the machine's load)
EXACT_STEP_LIMIT = 25_000


# ----------------------------------------------------------------- generic LQ game routes
def riccati_rhs_dense(H: np.ndarray, A: np.ndarray, S: np.ndarray, G: np.ndarray) -> np.ndarray:
    """dH_i/dt of eq. 22 for dense stacks ``H, S, G`` of shape (N, n, n)."""
    P = np.einsum("jab,jbc->ac", S, H)
    return -H @ A - A.T @ H - G + H @ P


class _BudgetExceeded(RuntimeError):
    """An explicit integration needed more right-hand sides than its budget (a stiff problem)."""


class RiccatiSolution:
    """What :func:`integrate_riccati` returns: ``H(0)``, where it settled, and the integrator's result."""

    def __init__(self, H0: np.ndarray, settled_at: float | None, sol) -> None:
        #: ``H_i(0)``, (N, n, n) or the compressed stack the right-hand side works on
        self.H0 = H0
        #: reversed time s = T - t at which dH/ds fell below the steady tolerance (None: it did not)
        self.settled_at = settled_at
        #: scipy's OdeResult over s in [0, settled_at or T] (dense in s if asked for)
        self.sol = sol


def integrate_riccati(rhs, Hf: np.ndarray, T: float, *, rtol: float = 1e-10, atol: float = 1e-10,
                      dense_output: bool = False, steady_tol: float = STEADY_TOL,
                      max_evals: int = MAX_EVALS) -> RiccatiSolution:
    """Integrate ``dH/dt = rhs(H)`` backwards from ``H(T) = Hf`` to ``t = 0``.

    Integrates in reversed time ``s = T - t`` with DOP853, at most ``max_evals`` right-hand
    sides (more means a stiff problem: :class:`FormationGame` then takes exact steps,
    :func:`riccati_by_exact_steps`).
    The equations are autonomous, so once ``max|dH/ds| <= steady_tol * max|H|`` the solution
    has settled and stays there: integration stops and ``H(0)`` is the settled value (what a
    long horizon's receding-horizon gain converges to). Only ``H`` is integrated: a companion
    such as F(T) grows like ``e^{|lambda| s}`` and overflows on long horizons.

    Raises
    ------
    NoEquilibriumError
        If the solution escapes (|H| grows past ``ESCAPE_FACTOR`` times its terminal size):
        the equilibrium does not exist on [0, T].
    RuntimeError
        If the integration needs more than ``max_evals`` right-hand sides (a guard against hangs).
    """
    shape, limit = Hf.shape, ESCAPE_FACTOR * (1.0 + np.abs(Hf).max())
    calls = [0]

    def f(_s, y, budget):
        calls[0] += 1
        if calls[0] > budget:
            raise _BudgetExceeded(f"the Riccati integration needed more than {budget} right-hand sides: the "
                                  "game is stiff (use FormationGame, which then takes exact steps)")
        return -rhs(y.reshape(shape)).ravel()

    def escape(_s, y, _budget):
        m = np.abs(y).max()
        return limit - m if np.isfinite(m) else -1.0

    def settled(s, y, _budget):
        if s <= 0.0:
            return 1.0
        d = np.abs(rhs(y.reshape(shape))).max()
        return d - steady_tol * max(np.abs(y).max(), 1e-300) if np.isfinite(d) else 1.0

    escape.terminal = True
    settled.terminal, settled.direction = True, -1
    with np.errstate(over="ignore", invalid="ignore"):
        sol = scipy.integrate.solve_ivp(f, (0.0, T), Hf.ravel(), method="DOP853", rtol=rtol, atol=atol,
                                        events=(escape, settled), dense_output=dense_output, args=(max_evals,))
    if sol.t_events[0].size or not np.all(np.isfinite(sol.y[:, -1])) or sol.status == -1:
        t_escape = T - sol.t[-1]
        raise NoEquilibriumError(
            f"the coupled Riccati solution escapes in finite time at t = {t_escape:.4g} s "
            f"inside the horizon [0, {T:g}] s: the open-loop Nash equilibrium does not "
            f"exist for this horizon; choose a shorter horizon"
        )
    settled_at = float(sol.t_events[1][0]) if sol.t_events[1].size else None
    return RiccatiSolution(sol.y[:, -1].reshape(shape), settled_at, sol)


def _overflows(final_a_cl: np.ndarray, T: float) -> bool:
    """Whether F(T) would grow past ~e^300: its fastest closed-loop mode times the horizon."""
    return float(np.abs(np.linalg.eigvals(final_a_cl).real).max()) * T > 300.0


def closed_form_condition(A, S, G, Hf, T: float, final_a_cl: np.ndarray) -> float:
    """cond(F(T)) of the closed form, ``F(T) = [I 0 ... 0] e^{-MT} [I; H_f]``, or inf where it overflows."""
    if _overflows(final_a_cl, T):
        return math.inf
    n = A.shape[0]
    with np.errstate(over="ignore", invalid="ignore"):
        Phi = scipy.linalg.expm(-hamiltonian(A, S, G) * T)
        F = Phi[:n] @ np.vstack([np.eye(n)] + list(Hf))
        c = float(np.linalg.cond(F)) if np.all(np.isfinite(F)) else math.inf
    return c if math.isfinite(c) else math.inf


def transition_condition(a_cl, T: float, settled_at: float | None, final_a_cl: np.ndarray) -> float:
    """cond(F(T)) with ``dF/ds = -A_cl(s) F``, ``F(0) = I`` (the closed form's matrix), or inf.

    ``a_cl(s)`` gives the closed-loop matrix along reversed time up to ``settled_at``, after
    which it is the constant
    ``final_a_cl`` (its value at t = 0). F grows like ``e^{|Re lambda| T}`` for the fastest
    closed-loop mode: where that overflows, the condition number is reported as inf without
    computing F (it is then meaningless anyway, and the Riccati route does not need it).
    """
    if _overflows(final_a_cl, T):
        return math.inf
    n = final_a_cl.shape[0]
    s_end = T if settled_at is None else min(settled_at, T)
    with np.errstate(over="ignore", invalid="ignore"):
        sol = scipy.integrate.solve_ivp(lambda s, y: -(a_cl(s) @ y.reshape(n, n)).ravel(), (0.0, s_end),
                                        np.eye(n).ravel(), method="DOP853", rtol=1e-10, atol=1e-12)
        F = sol.y[:, -1].reshape(n, n)
        if T > s_end:
            F = scipy.linalg.expm(-final_a_cl * (T - s_end)) @ F
        c = float(np.linalg.cond(F)) if np.all(np.isfinite(F)) else math.inf
    return c if math.isfinite(c) else math.inf


def riccati_by_exact_steps(A, S, G, Hf, T: float, *, steady_tol: float = STEADY_TOL,
                           max_steps: int = EXACT_STEP_LIMIT) -> tuple[np.ndarray, float | None]:
    """``H_i(0)`` by exact steps of the linear Hamiltonian flow: the stiff route.

    Over a step h the Riccati solution maps exactly as ``[F; W] = e^{-M h} [I; H(s)]``,
    ``H_i(s + h) = W_i F^{-1}`` (the closed form of Sec. 6.1 over one step), so a stiff
    problem costs no accuracy. With ``h = EXACT_STEP_REACH / max|eig M|`` every F is well conditioned;
    ``det F`` starts at 1 within a step, so a sign change marks a finite escape inside it.

    Returns ``(H0, settled_at)``; raises :class:`NoEquilibriumError` on an escape and
    ``RuntimeError`` when the solution has neither settled nor reached ``T`` after ``max_steps``
    steps. The budget counts steps, not seconds, so whether a game solves does not depend on how
    busy the machine is.
    """
    max_steps = integer("max_steps", max_steps, low=1)
    N, n, _ = S.shape
    M = hamiltonian(A, S, G)
    h = min(T, EXACT_STEP_REACH / max(np.abs(np.linalg.eigvals(M)).max(), 1e-12))
    steps = int(math.ceil(T / h))
    h = T / steps
    Phi = scipy.linalg.expm(-M * h)
    H = Hf.copy()
    limit = ESCAPE_FACTOR * (1.0 + np.abs(Hf).max())
    for k in range(steps):
        Y = Phi @ np.vstack([np.eye(n)] + list(H))
        F = Y[:n]
        sign, _ = np.linalg.slogdet(F)
        new = np.linalg.solve(F.T, Y[n:].reshape(N, n, n).transpose(0, 2, 1)).transpose(0, 2, 1)
        if sign <= 0 or not np.all(np.isfinite(new)) or np.abs(new).max() > limit:
            raise NoEquilibriumError(
                f"the coupled Riccati solution escapes in finite time at t = {T - (k + 1) * h:.4g} s "
                f"inside the horizon [0, {T:g}] s: the open-loop Nash equilibrium does not exist for "
                f"this horizon; choose a shorter horizon")
        moved = np.abs(new - H).max() / h
        H = new
        if moved <= steady_tol * np.abs(H).max():
            return H, (k + 1) * h
        if k + 1 >= max_steps and k + 1 < steps:
            raise RuntimeError(f"the exact-step Riccati route used its budget of {max_steps} steps of {h:.3g} s "
                               f"({k + 1} of the {steps} the horizon needs) without settling: the game's time "
                               f"scales are too far apart for this horizon")
    return H, None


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
    settled_at : float or None
        Reversed time ``T - t`` [s] by which the Riccati solution had settled (the
        integration stopped there); None if it was still moving at t = 0.
    cond_F : float
        Condition number of ``F(T)`` (large for long horizons, inf where F overflows; not a
        reason to refuse: the Riccati route does not use F). Computed when first read; nan for a
        stiff game too big for the Hamiltonian's exponential (not computed).
    """

    H0: np.ndarray
    gain_axis: np.ndarray
    settled_at: float | None = None
    _cond: Callable[[], float] | None = field(default=None, repr=False, compare=False)

    @functools.cached_property
    def cond_F(self) -> float:
        return math.nan if self._cond is None else self._cond()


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
            raise ArgumentTypeError(f"formation must be a Formation, got {type(formation).__name__}")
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

    def riccati_rhs(self, Hc: np.ndarray) -> np.ndarray:
        """Structured eq. 22 on the compressed per-axis stacks of :meth:`compress`.

        ``H A`` moves position columns to velocity columns, ``A^T H`` position rows to
        velocity rows (rows come in [position, velocity] pairs), and ``sum_j S_j H_j`` only
        gathers the own velocity row of each ``H_j``: with R rows kept per player a
        right-hand side costs ``N * R * N * 2N`` multiply-adds (``3 N (2N)^3`` for the dense
        products of :func:`riccati_rhs_dense`).
        """
        _, own = self._rows
        rinv = 1.0 / np.array(self.control_weight)
        HA = np.zeros_like(Hc)
        HA[:, :, 1::2] = Hc[:, :, 0::2]
        AtH = np.zeros_like(Hc)
        AtH[:, 1::2, :] = Hc[:, 0::2, :]
        Pv = Hc[np.arange(Hc.shape[0]), own, :] * rinv[:, None]  # (N, n): non-zero rows of P
        dH = -HA - AtH - self._G_compressed + Hc[:, :, 1::2] @ Pv
        return dH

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
        A, _, S, G, Hf = self._axis
        N = self.n_players
        small = (N + 1) * A.shape[0] <= 1200        # F(T) by the Hamiltonian's exponential
        stiff = False
        try:   # the structured right-hand side, explicit: fast for every non-stiff game
            res = integrate_riccati(self.riccati_rhs, self.compress(Hf), self.horizon, max_evals=EXPLICIT_EVALS)
            H0, settled_at = self.expand(res.H0), res.settled_at
        except _BudgetExceeded:   # stiff (small control weight, large weights): exact steps
            H0, settled_at = riccati_by_exact_steps(A, S, G, Hf, self.horizon)
            stiff = True
        gain = H0[np.arange(N), 2 * np.arange(N) + 1, :] / np.array(self.control_weight)[:, None]
        T = self.horizon

        def cond() -> float:   # on first read: solving does not need it
            final = self._closed_loop(self.compress(H0))
            if small:
                return closed_form_condition(A, S, G, Hf, T, final)
            if stiff:      # not computed: the exact steps keep no dense solution of a game this big
                return math.nan
            # along the Riccati solution, integrated again with dense output (no (N+1) 2N square matrix)
            dense = integrate_riccati(self.riccati_rhs, self.compress(Hf), T, dense_output=True).sol.sol
            shape = self.compress(Hf).shape
            return transition_condition(lambda s: self._closed_loop(dense(s).reshape(shape)), T, settled_at, final)
        return GameSolution(H0=H0, gain_axis=gain, settled_at=settled_at, _cond=cond)

    def _closed_loop(self, Hc: np.ndarray) -> np.ndarray:
        """``A - sum_j S_j H_j`` (per axis) of a compressed stack: the loop along which F evolves."""
        A = self._axis[0]
        _, own = self._rows
        Pv = Hc[np.arange(Hc.shape[0]), own, :] / np.array(self.control_weight)[:, None]
        P = np.zeros_like(A)
        P[1::2] = Pv
        return A - P

    def closed_form(self) -> tuple[np.ndarray, np.ndarray]:
        """``(H0, F(T))`` per axis by the closed form (cross-check; short horizons only)."""
        A, _, S, G, Hf = self.axis_matrices()
        return closed_form_solution(A, S, G, Hf, self.horizon)

    # analysis ---------------------------------------------------------------
    def gain(self) -> np.ndarray:
        """Full receding-horizon gain K, shape (N m, 2 N m): ``u = u_ref - K (z - z_d)``."""
        return np.kron(self.solve().gain_axis, np.eye(self.formation.dim))

    def closed_loop_eigenvalues(self, dt: float | None = None, *, gain: np.ndarray | None = None) -> np.ndarray:
        """Eigenvalues of ``A - B K`` (``dt=None``) or of the sampled ZOH loop with step dt.

        ``gain``: another per-axis gain (N, 2N) on the same team (default: the Nash gain),
        e.g. the cooperative optimum's (:mod:`formation_env.control.cooperative`). Each
        eigenvalue has multiplicity m in the full system (the axes decouple).
        """
        A, B, _, _, _ = self.axis_matrices()
        K = self.solve().gain_axis if gain is None else gain
        if dt is None:
            return np.linalg.eigvals(A - B.T @ K)
        Phi, Gam = self.sampled_matrices(dt)
        return np.linalg.eigvals(Phi - Gam @ K)

    def sampled_matrices(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(Φ (2N, 2N), Γ (2N, N))``: the team's ZOH step per axis, ``e+ = Φ e + Γ u``."""
        Phi, Gam = zoh_matrices(positive("dt", dt))
        N = self.n_players
        return np.kron(np.eye(N), Phi), np.kron(np.eye(N), Gam)

    def stability(self, dt: float, *, gain: np.ndarray | None = None) -> dict:
        """Continuous and sampled stability margins of the receding-horizon loop (``gain``: as
        :meth:`closed_loop_eigenvalues`)."""
        cont = self.closed_loop_eigenvalues(gain=gain)
        disc = self.closed_loop_eigenvalues(dt, gain=gain)
        return {
            "max_real_part": float(cont.real.max()),
            "continuous_stable": bool(cont.real.max() < 0),
            "spectral_radius": float(np.abs(disc).max()),
            "sampled_stable": bool(np.abs(disc).max() < 1),
        }

    def largest_stable_dt(self, dt_max: float, *, iterations: int = 50, gain: np.ndarray | None = None) -> float:
        """The largest sample time in (0, dt_max] below which the sampled loop is stable (bisection).

        0.0 if the continuous loop itself is unstable. ``gain``: as :meth:`closed_loop_eigenvalues`.
        """
        st = self.stability(dt_max, gain=gain)
        if not st["continuous_stable"]:
            return 0.0
        if st["sampled_stable"]:
            return float(dt_max)
        lo, hi = 0.0, float(dt_max)
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            if np.abs(self.closed_loop_eigenvalues(mid, gain=gain)).max() < 1:
                lo = mid
            else:
                hi = mid
        return lo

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

r"""The cooperative optimum of the formation game: one planner minimising the players' summed cost.

The price of anarchy of the thesis's game compares the Nash equilibrium's :math:`\sum_i J_i`
with the least any controller can make that sum. Summed, the players' costs
(:mod:`formation_env.control.game`) are one LQ problem,

.. math::
    J = \sum_i J_i = e(T)^T \Big(\sum_i H_{if}\Big) e(T)
        + \int_0^T e^T \Big(\sum_i G_i\Big) e + \sum_i u_i^T R_{ii} u_i \, dt,
    \qquad \dot e = A e + \sum_j B_j u_j,

whose optimum from any ``e(0)`` is ``u_i = -R_ii^{-1} B_i^T P(t) e`` with the symmetric
Riccati equation

.. math::
    \dot P = -P A - A^T P - \sum_i G_i + P \Big(\sum_j S_j\Big) P, \qquad P(T) = \sum_i H_{if}:

the game's eq. 22 for a single player who holds every input, so the game's own routes
(:func:`~formation_env.control.game.integrate_riccati`, the exact steps where stiff) solve it.
The optimal sum over the horizon is ``e(0)^T P(0) e(0)``. Applied in receding horizon with the
game's T, the law is the constant gain ``K_i = R_ii^{-1} B_i^T P(0)``, used in place of the
Nash gain with the reference's obstacle layer unchanged (:class:`CooperativeNSBPolicy`).

A centralised law: every vehicle's command uses the whole team's state, as the Nash gain
does too (:meth:`~formation_env.control.game.FormationGame.non_neighbour_gain`).
"""

from __future__ import annotations

import functools

import numpy as np

from .game import (
    EXPLICIT_EVALS,
    FormationGame,
    _BudgetExceeded,
    integrate_riccati,
    riccati_by_exact_steps,
    riccati_rhs_dense,
)
from .nash_nsb import PRESETS, NashNSBBCPolicy, scenario_params
from .registry import register_policy


def team_matrices(game: FormationGame) -> tuple[np.ndarray, ...]:
    """``(A, S, G, Hf)`` of the one-player problem, per axis: ``S, G, Hf`` are (1, 2N, 2N) sums."""
    A, _, S, G, Hf = game.axis_matrices()
    return A, S.sum(axis=0, keepdims=True), G.sum(axis=0, keepdims=True), Hf.sum(axis=0, keepdims=True)


def cooperative_riccati(game: FormationGame) -> np.ndarray:
    """``P(0)`` per axis, (2N, 2N): the optimal summed cost from ``e(0)`` is ``e0^T P(0) e0`` (per axis)."""
    return _cooperative_cached(game._key())


def cooperative_gain(game: FormationGame) -> np.ndarray:
    """The receding-horizon gain (N, 2N) per axis: ``K_i = P(0)[own velocity row] / r_i``."""
    P0 = cooperative_riccati(game)
    N = game.n_players
    return P0[2 * np.arange(N) + 1, :] / np.array(game.control_weight)[:, None]


@functools.lru_cache(maxsize=64)
def _cooperative_cached(key) -> np.ndarray:
    formation, T, g, h, r = key
    game = FormationGame(formation, T, leader_weight=g, leader_terminal_weight=h, control_weight=r)
    A, S, G, Hf = team_matrices(game)
    try:
        P0 = integrate_riccati(lambda H: riccati_rhs_dense(H, A, S, G), Hf, T, max_evals=EXPLICIT_EVALS).H0
    except _BudgetExceeded:   # stiff: the exact steps, as for the game
        P0, _ = riccati_by_exact_steps(A, S, G, Hf, T)
    P0 = 0.5 * (P0[0] + P0[0].T)          # symmetric; the integration keeps it so to rounding
    P0.setflags(write=False)
    return P0


def nash_summed_cost(game: FormationGame) -> np.ndarray:
    r"""``X(0)`` per axis, (2N, 2N): the Nash equilibrium's summed cost over the horizon is ``e0^T X(0) e0``.

    Along the open-loop equilibrium ``u_i = -R_ii^{-1} B_i^T H_i(t) e`` (the game's own
    synthesis), the state obeys ``e' = A_cl(t) e`` with ``A_cl = A - Σ_j S_j H_j``, so
    ``Σ_i J_i`` is a quadratic form in e0, ``X(0)``, from the Lyapunov equation
    ``-X' = A_cl^T X + X A_cl + Σ_i (G_i + H_i^T S_i H_i)``, ``X(T) = Σ_i H_if``, integrated
    backwards with the coupled Riccati equations.
    """
    A, _, S, G, Hf = game.axis_matrices()
    N, n, _ = S.shape
    G_sum = G.sum(axis=0)

    def rhs(Y):
        H, X = Y[:N], Y[N]
        closed = A - np.einsum("jab,jbc->ac", S, H)
        dX = -(closed.T @ X + X @ closed + G_sum + np.einsum("iba,ibc,icd->ad", H, S, H))
        return np.concatenate([riccati_rhs_dense(H, A, S, G), dX[None]])
    Y = integrate_riccati(rhs, np.concatenate([Hf, Hf.sum(axis=0)[None]]), game.horizon,
                          max_evals=10 * EXPLICIT_EVALS, steady_tol=0.0).H0
    return 0.5 * (Y[N] + Y[N].T)


def open_loop_price_of_anarchy(game: FormationGame) -> tuple[float, np.ndarray]:
    """The worst ratio ``Σ J_i(Nash) / Σ J_i(cooperative)`` over initial errors, for one game
    over its horizon (no receding), and the per-axis error e0 that attains it.

    The largest generalised eigenvalue of ``(X(0), P(0))`` (:func:`nash_summed_cost`,
    :func:`cooperative_riccati`): the one-shot game's price of anarchy, every e0 counted.
    """
    import scipy.linalg

    values, vectors = scipy.linalg.eigh(nash_summed_cost(game), cooperative_riccati(game))
    return float(values[-1]), vectors[:, -1] / np.linalg.norm(vectors[:, -1])


class CooperativeNSBPolicy(NashNSBBCPolicy):
    """The cooperative LQ optimum of Σ J_i as the nominal law, with the reference's obstacle layer.

    Everything but the gain is :class:`~formation_env.control.nash_nsb.NashNSBBCPolicy`'s (the
    same parameters, avoidance, saturation and compiled kernel), so against the reference it
    measures what playing Nash costs the team: the price of anarchy.
    """

    description = "cooperative LQ optimum of Σ J_i (one planner) + the reference's obstacle layer"
    law_name = "cooperative"

    def _nominal_gain(self) -> np.ndarray:
        return cooperative_gain(self.game)


def _cooperative(avoid_preset: str | None, scenario, seed=None) -> CooperativeNSBPolicy:
    """Registry factory: the scenario's own reference settings (None), or a preset's."""
    params = scenario_params(scenario) if avoid_preset is None else PRESETS[avoid_preset]
    return CooperativeNSBPolicy(scenario, params=params)


# not in the default suite: its tables are the package's comparison against the reference;
# the price of anarchy is a study of the game (scripts/price_of_anarchy.py)
register_policy("coop", functools.partial(_cooperative, "nash"),
                "cooperative LQ optimum of Σ J_i (one planner), no avoidance", in_default_suite=False)
register_policy("coop-nsb", functools.partial(_cooperative, None),
                "cooperative LQ optimum of Σ J_i + the scenario's reference obstacle layer (price of anarchy)",
                in_default_suite=False)

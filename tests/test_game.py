"""The formation game against closed forms, an independent dense route and its defining property."""

import math

import numpy as np
import pytest
import scipy.linalg
from guards import no_hang
from hypothesis import given, settings
from hypothesis import strategies as st

from formation_env import Formation, FormationGame, NoEquilibriumError, line, triangle
from formation_env.control.game import (
    EXACT_STEP_REACH,
    closed_form_solution,
    hamiltonian,
    integrate_riccati,
    open_loop_equilibrium,
    riccati_by_exact_steps,
    riccati_rhs_dense,
)
from formation_env.errors import ArgumentTypeError, InvalidArgumentError


def lone_vehicle(m=2):
    return Formation(np.zeros((1, m)), ())


def test_lone_vehicle_is_finite_horizon_lqr_and_tends_to_care():
    # one vehicle with its tracking term: -dH/dt = HA + A^T H + Q - H B R^-1 B^T H
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Q = 5.0 * np.eye(2)
    P = scipy.linalg.solve_continuous_are(A, B, Q, np.eye(1))
    K_care = (B.T @ P)[0]
    errs = []
    for T in (2.0, 5.0, 10.0, 20.0):
        game = FormationGame(lone_vehicle(), T)
        sol = game.solve()
        H0_closed, _ = game.closed_form()
        np.testing.assert_allclose(sol.H0, H0_closed, rtol=1e-8, atol=1e-9)
        errs.append(np.abs(sol.gain_axis[0] - K_care).max())
    assert all(b < a for a, b in zip(errs, errs[1:], strict=False))  # approaches monotonically
    assert errs[-1] < 1e-6
    assert errs[0] > 1e-3  # and short horizons really differ (the check can fail)


def test_structured_rhs_equals_dense_rhs_and_keeps_the_row_pattern():
    game = FormationGame(triangle(3), 10.0)
    A, _, S, G, _ = game.axis_matrices()
    Hc = np.random.default_rng(0).normal(size=game.compress(G).shape)
    H = game.expand(Hc)                                  # random H_i with the thesis's zero rows
    np.testing.assert_array_equal(game.compress(H), game.compress(game.expand(game.compress(H))))
    dense = riccati_rhs_dense(H, A, S, G)
    # eq. 22 keeps the block rows of non-neighbours zero (the thesis's claim) ...
    np.testing.assert_array_equal(game.expand(game.compress(dense)), dense)
    # ... and the compressed right-hand side is the dense one on the rows that are kept
    np.testing.assert_allclose(game.expand(game.riccati_rhs(game.compress(H))), dense, atol=1e-12)


def test_riccati_residual_along_the_solution():
    game = FormationGame(line(4), 4.0)
    A, _, S, G, Hf = game.axis_matrices()
    sol = integrate_riccati(lambda H: riccati_rhs_dense(H, A, S, G), Hf, 4.0, dense_output=True).sol
    h = 1e-4
    for s in (0.5, 1.7, 3.2):
        H = sol.sol(s).reshape(Hf.shape)
        dH_ds = (sol.sol(s + h) - sol.sol(s - h)).reshape(Hf.shape) / (2 * h)
        # s = T - t, so dH/ds = -dH/dt = -(eq. 22)
        resid = dH_ds + riccati_rhs_dense(H, A, S, G)
        assert np.abs(resid).max() < 1e-6 * np.abs(dH_ds).max()


@pytest.mark.parametrize("formation,T,tol", [(line(4), 3.0, 1e-9), (triangle(4), 10.0, 1e-6)])
def test_closed_form_agrees_with_riccati_integration(formation, T, tol):
    game = FormationGame(formation, T)
    sol = game.solve()
    H0c, F = game.closed_form()
    scale = np.abs(sol.H0).max()
    assert np.abs(H0c - sol.H0).max() < tol * scale
    # cond(F(T)) from the transition matrix integrated with the Riccati equations agrees
    assert sol.cond_F == pytest.approx(np.linalg.cond(F), rel=1e-3)


def test_axes_decouple_full_dense_problem_equals_kron_of_per_axis():
    game = FormationGame(line(3), 3.0)
    A, Bf, S, G, Hf = game.full_matrices()
    H0_full = integrate_riccati(lambda H: riccati_rhs_dense(H, A, S, G), Hf, 3.0).H0
    H0_axis = game.solve().H0
    np.testing.assert_allclose(H0_full, np.stack([np.kron(h, np.eye(2)) for h in H0_axis]), atol=1e-9)
    # and the gain is R_ii^-1 B_i^T H_i(0), stacked
    K = np.vstack([Bf[i].T @ H0_full[i] for i in range(3)])
    np.testing.assert_allclose(game.gain(), K, atol=1e-9)


def test_thesis_triangle_gain_properties():
    game = FormationGame(triangle(4), 10.0)
    sol = game.solve()
    assert game.gain().shape == (20, 40)
    st = game.stability(0.1)
    assert st["continuous_stable"] and st["sampled_stable"]
    assert 1e9 < sol.cond_F < 1e11  # about 1e10 at T = 10 s (design notes)
    nn = game.non_neighbour_gain()
    # the law is NOT distributed: non-neighbour gains are small but clearly non-zero
    assert 0.05 < nn["max_non_neighbour_entry"] < 0.2
    assert 3.0 < nn["max_entry"] < 4.0
    assert nn["max_share"] > 1e-4
    # ... while the thesis's true claim holds: block rows of H_i of non-neighbours vanish
    f = game.formation
    for i in range(f.n_vehicles):
        local = set(f.neighbours(i)) | {i}
        for j in set(range(f.n_vehicles)) - local:
            assert np.abs(sol.H0[i, 2 * j:2 * j + 2, :]).max() < 1e-12


def test_solution_is_cached_and_read_only():
    g1, g2 = FormationGame(triangle(4), 10.0), FormationGame(triangle(4), 10.0)
    assert g1.solve() is g2.solve()
    with pytest.raises(ValueError):
        g1.solve().gain_axis[0, 0] = 1.0


def test_long_horizons_work_despite_huge_condition_number():
    sol = FormationGame(triangle(4), 40.0).solve()
    assert sol.cond_F > 1e15
    assert np.all(np.isfinite(sol.gain_axis))
    # the gain has converged: T = 40 and T = 20 agree
    np.testing.assert_allclose(sol.gain_axis, FormationGame(triangle(4), 20.0).solve().gain_axis, atol=1e-5)


def test_finite_escape_is_refused_and_matches_singular_F():
    # scalar game with an indefinite weight: H(t) = -tan(T - t) escapes at T - t = pi/2
    A, S, G, Hf = np.zeros((1, 1)), np.ones((1, 1, 1)), -np.ones((1, 1, 1)), np.zeros((1, 1, 1))
    rhs = lambda H: riccati_rhs_dense(H, A, S, G)  # noqa: E731
    H0 = integrate_riccati(rhs, Hf, 1.0).H0
    assert H0[0, 0, 0] == pytest.approx(-math.tan(1.0), rel=1e-8)
    _, F = closed_form_solution(A, S, G, Hf, 1.0)
    assert F[0, 0] == pytest.approx(math.cos(1.0))  # F(T) = cos T: singular at pi/2
    with pytest.raises(NoEquilibriumError, match="escapes in finite time"):
        integrate_riccati(rhs, Hf, 2.0)
    # the exact-step (stiff) route: the same value, the same refusal
    H0_steps, _ = riccati_by_exact_steps(A, S, G, Hf, 1.0)
    assert H0_steps[0, 0, 0] == pytest.approx(-math.tan(1.0), rel=1e-10)
    with pytest.raises(NoEquilibriumError, match="escapes in finite time"):
        riccati_by_exact_steps(A, S, G, Hf, 2.0)


def _solve_without_hanging(formation, T, **kw):
    with no_hang():
        return FormationGame(formation, T, **kw).solve(use_cache=False)


def test_long_horizons_settle_and_equal_the_converged_gain():
    short = FormationGame(triangle(4), 40.0).solve()
    for T in (1e3, 1e4):
        sol = _solve_without_hanging(triangle(4), T)
        assert sol.settled_at is not None and sol.settled_at < 100.0
        np.testing.assert_allclose(sol.gain_axis, short.gain_axis, atol=1e-6)
        assert sol.cond_F == math.inf                     # F(T) overflows: reported, not used
    # a lone vehicle over 10^4 s is the infinite-horizon LQR: scipy's algebraic Riccati solution
    A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    for r in (1.0, 1e-6):
        P = scipy.linalg.solve_continuous_are(A, B, 5.0 * np.eye(2), r * np.eye(1))
        sol = _solve_without_hanging(lone_vehicle(), 1e4, control_weight=r)
        np.testing.assert_allclose(sol.gain_axis[0], (B.T @ P)[0] / r, rtol=1e-6)


@pytest.mark.parametrize("kw", [dict(control_weight=1e-6), dict(control_weight=1e-3), dict(leader_weight=1e6),
                                dict(leader_weight=1e6, leader_terminal_weight=1e6), "edges"],
                         ids=["r=1e-6", "r=1e-3", "g=1e6", "g=h=1e6", "edge weights 1e6"])
def test_stiff_games_solve_without_hanging(kw):
    f = triangle(4)
    if kw == "edges":
        f, kw = Formation(f.offsets, f.edges, running_weights=[1e6] * len(f.edges),
                          terminal_weights=[1e6] * len(f.edges)), {}
    sol = _solve_without_hanging(f, 10.0, **kw)
    assert np.all(np.isfinite(sol.gain_axis))
    game = FormationGame(f, 10.0, **kw)
    assert game.stability(0.01)["continuous_stable"]


def test_the_exact_step_budget_counts_steps_not_seconds():
    """The stiff route's guard is a step count: the same game gives the same answer on a busy machine."""
    f = triangle(4)
    f = Formation(f.offsets, f.edges, running_weights=[1e6] * len(f.edges), terminal_weights=[1e6] * len(f.edges))
    A, _, S, G, Hf = FormationGame(f, 10.0).axis_matrices()
    H0, settled_at = riccati_by_exact_steps(A, S, G, Hf, 10.0)
    M = hamiltonian(A, S, G)
    steps = math.ceil(10.0 / (EXACT_STEP_REACH / np.abs(np.linalg.eigvals(M)).max()))
    used = round(settled_at / (10.0 / steps))            # the step at which it settled
    assert 1 < used < steps
    again, at = riccati_by_exact_steps(A, S, G, Hf, 10.0, max_steps=used)     # enough: the same answer
    np.testing.assert_array_equal(again, H0)
    assert at == settled_at
    with pytest.raises(RuntimeError, match=f"budget of {used - 1} steps .*{used - 1} of the {steps}"):
        riccati_by_exact_steps(A, S, G, Hf, 10.0, max_steps=used - 1)
    # a budget of exactly the horizon's steps reaches T without raising, settled or not
    short, at = riccati_by_exact_steps(A, S, G, Hf, 0.05, max_steps=math.ceil(0.05 * steps / 10.0))
    assert at is None and np.all(np.isfinite(short))
    for bad, err in ((0, InvalidArgumentError), (2.5, ArgumentTypeError), (True, ArgumentTypeError)):
        with pytest.raises(err, match="max_steps must be an int"):
            riccati_by_exact_steps(A, S, G, Hf, 10.0, max_steps=bad)


@pytest.mark.parametrize("kw", [dict(control_weight=1e-4), dict(leader_weight=1e6, leader_terminal_weight=1e6)])
def test_exact_steps_equal_the_ode_route_on_a_small_stiff_game(kw):
    """Second route for the stiff solver: the exact-step propagator against DOP853 run to the end."""
    game = FormationGame(line(3), 5.0, **kw)
    A, _, S, G, Hf = game.axis_matrices()
    ode = integrate_riccati(lambda H: riccati_rhs_dense(H, A, S, G), Hf, 5.0, max_evals=10**7).H0
    steps, _ = riccati_by_exact_steps(A, S, G, Hf, 5.0)
    np.testing.assert_allclose(steps, ode, rtol=1e-7, atol=1e-9 * np.abs(ode).max())


# ------------------------------------------------------------------ Nash property
def _discrete_costs(game, T, M, profile):
    """Each player's cost and best response on a grid of M piecewise-constant inputs.

    ``profile`` is (N, M): every player's input on each interval (one axis). Returns
    (J(profile) per player, J(best response to the others) per player).
    """
    A, B, S, G, Hf = game.axis_matrices()
    N, n = B.shape
    h = T / M
    big = np.zeros((n + N, n + N))
    big[:n, :n], big[:n, n:] = A, B.T
    E = scipy.linalg.expm(big * h)
    Phi, Gam = E[:n, :n], E[:n, n:]                     # exact ZOH, per-player input columns
    e0 = np.zeros(n)
    e0[0::2] = np.linspace(1.0, -0.5, N)                 # position errors
    e0[1::2] = 0.3
    # e_k = Phi^k e0 + sum_l Phi^(k-1-l) Gam u_l
    powers = [np.eye(n)]
    for _ in range(M):
        powers.append(Phi @ powers[-1])
    free = np.stack([powers[k] @ e0 for k in range(M + 1)])
    L = np.zeros((M + 1, n, N, M))
    for k in range(1, M + 1):
        for l in range(k):
            L[k, :, :, l] = powers[k - 1 - l] @ Gam
    w = np.full(M + 1, h)
    w[0] = w[-1] = h / 2
    r = np.array(game.control_weight)
    J, J_br = np.zeros(N), np.zeros(N)
    for i in range(N):
        Q = [w[k] * G[i] + (Hf[i] if k == M else 0) for k in range(M + 1)]
        others = free + np.einsum("knjl,jl->kn", np.delete(L, i, axis=2), np.delete(profile, i, axis=0))
        Li = L[:, :, i, :]                              # (M+1, n, M)

        def cost(U, Q=Q, others=others, Li=Li, i=i):
            e = others + Li @ U
            return sum(e[k] @ Q[k] @ e[k] for k in range(M + 1)) + h * r[i] * U @ U

        H_mat = sum(Li[k].T @ Q[k] @ Li[k] for k in range(M + 1)) + h * r[i] * np.eye(M)
        g = sum(Li[k].T @ Q[k] @ others[k] for k in range(M + 1))
        J[i], J_br[i] = cost(profile[i]), cost(np.linalg.solve(H_mat, -g))
    return J, J_br


def _equilibrium_profile(game, T, M, H0):
    A, B, S, G, _ = game.axis_matrices()
    N, n = B.shape
    e0 = np.zeros(n)
    e0[0::2] = np.linspace(1.0, -0.5, N)
    e0[1::2] = 0.3
    mids = (np.arange(M) + 0.5) * T / M
    _, psi = open_loop_equilibrium(A, S, G, H0, e0, mids)
    return -np.einsum("in,kin->ik", B, psi) / np.array(game.control_weight)[:, None]


def test_no_player_gains_by_deviating_alone():
    T, M = 2.0, 200
    game = FormationGame(line(3), T)
    profile = _equilibrium_profile(game, T, M, game.solve().H0)
    J, J_br = _discrete_costs(game, T, M, profile)
    assert np.all(J_br <= J + 1e-12)                 # a best response is never worse
    assert np.all((J - J_br) / J < 1e-6)             # and barely better (grid effects only)
    # the same check rejects a profile that is not an equilibrium: players solving the game
    # with the wrong horizon (4 s instead of 2 s)
    wrong = _equilibrium_profile(game, T, M, FormationGame(line(3), 4.0).solve().H0)
    Jw, Jw_br = _discrete_costs(game, T, M, wrong)
    assert np.max((Jw - Jw_br) / Jw) > 1e-2


def test_bad_game_arguments():
    with pytest.raises(TypeError, match="Formation"):
        FormationGame("triangle", 10.0)
    with pytest.raises(ValueError, match="horizon"):
        FormationGame(triangle(2), 0.0)
    with pytest.raises(ValueError, match="control_weight"):
        FormationGame(triangle(2), 1.0, control_weight=-1.0)
    with pytest.raises(ValueError, match="control_weight"):
        FormationGame(triangle(2), 1.0, control_weight=[1.0, 2.0])
    with pytest.raises(ValueError, match="leader_weight"):
        FormationGame(triangle(2), 1.0, leader_weight=float("nan"))


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 4), T=st.floats(0.5, 6.0), r=st.floats(1e-3, 10.0), g=st.floats(0.0, 50.0),
       w=st.lists(st.floats(0.1, 20.0), min_size=3, max_size=3))
def test_exact_steps_and_the_ode_agree_on_random_games(n, T, r, g, w):
    """Property: the stiff route and the explicit route give the same H(0) on random small games."""
    f = line(n)
    q = len(f.edges)
    f = Formation(f.offsets, f.edges, running_weights=w[:q], terminal_weights=w[-q:])
    game = FormationGame(f, T, leader_weight=g, leader_terminal_weight=g, control_weight=r)
    A, _, S, G, Hf = game.axis_matrices()
    ode = integrate_riccati(lambda H: riccati_rhs_dense(H, A, S, G), Hf, T, max_evals=10**7).H0
    steps, _ = riccati_by_exact_steps(A, S, G, Hf, T)
    np.testing.assert_allclose(steps, ode, rtol=1e-7, atol=1e-8 * np.abs(ode).max())

"""The cooperative optimum of Σ J_i (control/cooperative.py): its Riccati value against trajectories,
against the Nash equilibrium's summed cost, and as a policy with the reference's obstacle layer."""

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

import formation_env as fe
from formation_env.control.cooperative import CooperativeNSBPolicy, cooperative_gain, cooperative_riccati, team_matrices
from formation_env.control.game import closed_form_solution, hamiltonian
from formation_env.control.registry import default_policies, list_policies


def _game(formation, T=10.0, **kw):
    return fe.FormationGame(formation, T, **kw)


def _trajectory(A, S, G, H0, e0, T, steps=4000):
    """e(t) and the co-states psi_i(t) of the linear Hamiltonian flow, by exact steps of one expm
    (a route apart from the Riccati integration and from open_loop_equilibrium's expm per time).

    Forward in time the flow's unstable half grows like e^(|lambda| t) and amplifies the
    rounding of H0: the tests use horizons short enough for 1e-7 (T = 3 s here)."""
    N, n, _ = S.shape
    step = scipy.linalg.expm(hamiltonian(A, S, G) * (T / steps))
    y = np.concatenate([e0] + [H0[i] @ e0 for i in range(N)])
    ys = [y]
    for _ in range(steps):
        y = step @ y
        ys.append(y)
    ys = np.array(ys)
    return np.linspace(0.0, T, steps + 1), ys[:, :n], ys[:, n:].reshape(-1, N, n)


def _nash_costs(game, e0):
    """Each player's J_i over the horizon of the open-loop Nash play from e0 (per axis), by Simpson's rule."""
    A, B, S, G, Hf = game.axis_matrices()
    r = np.asarray(game.control_weight)
    t, e, psi = _trajectory(A, S, G, game.solve().H0, e0, game.horizon)
    u = -np.einsum("in,tin->ti", B, psi) / r                        # u_i = -R_ii^-1 B_i^T psi_i
    run = np.einsum("tn,inm,tm->ti", e, G, e) + r * u ** 2
    return np.einsum("n,inm,m->i", e[-1], Hf, e[-1]) + scipy.integrate.simpson(run, x=t, axis=0)


def _planner_cost(game, e0):
    """Σ J_i over the horizon of the cooperative optimum's play from e0, by Simpson's rule."""
    A, B = game.axis_matrices()[:2]
    _, S1, G1, Hf1 = team_matrices(game)
    r = np.asarray(game.control_weight)
    t, e, psi = _trajectory(A, S1, G1, cooperative_riccati(game)[None], e0, game.horizon)
    u = -np.einsum("in,tn->ti", B, psi[:, 0]) / r                    # every input from the one co-state
    run = np.einsum("tn,nm,tm->t", e, G1[0], e) + (r * u ** 2).sum(axis=1)
    return e[-1] @ Hf1[0] @ e[-1] + scipy.integrate.simpson(run, x=t)


@pytest.mark.parametrize("formation", [fe.line(3), fe.wedge(5), fe.get_scenario("Formation-Free-v0").formation])
def test_the_optimal_sum_is_e0_P0_e0_along_the_optimal_trajectory(formation):
    game = _game(formation, T=3.0, control_weight=0.7)
    P0 = cooperative_riccati(game)
    rng = np.random.default_rng(0)
    for _ in range(3):
        e0 = rng.normal(size=P0.shape[0])
        assert _planner_cost(game, e0) == pytest.approx(e0 @ P0 @ e0, rel=1e-7)


@pytest.mark.parametrize("formation", [fe.line(4), fe.wedge(5), fe.get_scenario("Formation-Free-v0").formation])
def test_no_nash_play_has_a_lower_summed_cost_than_the_cooperative_optimum(formation):
    game = _game(formation, T=3.0)
    P0 = cooperative_riccati(game)
    rng = np.random.default_rng(1)
    gaps = []
    for _ in range(4):
        e0 = rng.normal(size=P0.shape[0])
        nash = _nash_costs(game, e0).sum()
        best = e0 @ P0 @ e0
        assert best <= nash * (1 + 1e-9)
        gaps.append(nash / best)
    assert max(gaps) > 1.001          # the game does pay for its anarchy somewhere


def test_the_riccati_value_equals_the_closed_form_and_a_plain_integration():
    game = _game(fe.wedge(5), T=2.0)
    A, S1, G1, Hf1 = team_matrices(game)
    H0, _ = closed_form_solution(A, S1, G1, Hf1, game.horizon)
    np.testing.assert_allclose(cooperative_riccati(game), H0[0], rtol=1e-8, atol=1e-10)
    # the thesis's horizon: the closed form is ill-conditioned there; integrate -dP/dt plainly
    game = _game(fe.get_scenario("Formation-Free-v0").formation, T=10.0)
    A, S1, G1, Hf1 = team_matrices(game)
    n = A.shape[0]

    def back(_s, y):
        P = y.reshape(n, n)
        return (P @ A + A.T @ P + G1[0] - P @ S1[0] @ P).ravel()
    sol = scipy.integrate.solve_ivp(back, (0.0, 10.0), Hf1[0].ravel(), method="LSODA", rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(cooperative_riccati(game), sol.y[:, -1].reshape(n, n), rtol=0, atol=1e-8)


def test_a_lone_vehicle_plays_the_cooperative_optimum():
    game = _game(fe.line(1), leader_weight=2.0, leader_terminal_weight=3.0, control_weight=0.5)
    np.testing.assert_allclose(cooperative_gain(game), game.solve().gain_axis, rtol=1e-9, atol=1e-12)


def test_the_policy_is_the_reference_with_the_cooperative_gain():
    sid = "Formation-RandomObstacles-v0"
    sc = fe.get_scenario(sid)
    coop, nash = fe.make_policy("coop-nsb", sid), fe.make_policy(sc.reference_policy, sid)
    assert isinstance(coop, CooperativeNSBPolicy) and coop.params == nash.params
    np.testing.assert_array_equal(coop.gain, np.kron(cooperative_gain(coop.game), np.eye(2)))
    assert not np.allclose(coop.gain, nash.gain)
    # the compiled kernel runs it (its plan carries the gain) and equals the array code
    a = fe.simulate(sc, coop, seed=4, compiled=True)
    b = fe.simulate(sc, CooperativeNSBPolicy(sc, compiled=False), seed=4, compiled=False)
    np.testing.assert_allclose(a.p, b.p, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.player_costs, b.player_costs, rtol=1e-9)


def test_the_cooperative_law_without_avoidance_is_minus_K_e():
    sid = "Formation-Free-v0"       # a straight reference at constant speed: no feed-forward
    env = fe.parallel_env(sid, reference_info=False)
    env.reset(seed=2)
    s = env.state()
    pol = fe.make_policy("coop", sid)
    x = pol.layout.unpack(s[None])
    ez = np.concatenate([x["p"] - x["p_d"], x["v"] - x["v_d"]], axis=-1)[0].reshape(-1)   # [p_0, v_0, p_1, ...]
    want = -(pol.gain @ ez)
    assert np.abs(want).max() < pol.scenario.u_max                                       # not saturated
    np.testing.assert_allclose(pol(s).reshape(-1), want, rtol=1e-10, atol=1e-12)


def test_cooperative_policies_are_registered_outside_the_default_suite():
    assert {"coop", "coop-nsb"} <= set(list_policies())
    assert not {"coop", "coop-nsb"} & set(default_policies())
    with pytest.raises(fe.FormationEnvError, match="in_default_suite"):
        fe.register_policy("x-never", lambda sc, seed=None: None, in_default_suite="no")


def test_an_unstable_cooperative_loop_is_refused_with_its_name():
    import dataclasses

    sc = dataclasses.replace(fe.get_scenario("Formation-Free-v0"), dt=2.0)
    with pytest.raises(fe.UnstableSamplingError, match="cooperative formation loop"):
        CooperativeNSBPolicy(sc)


def test_the_price_of_anarchy_table_pairs_the_seeds_of_each_scenario(tmp_path, script):
    mod = script("price_of_anarchy")
    sid = "Formation-Free-v0"

    def row(policy, seed, cost, hit=0):
        return {"policy": policy, "scenario": sid, "seed": seed, "cost_total": cost, "player_costs": [cost],
                "obstacle_collisions": hit, "vehicle_collisions": 0}
    rows = [row("nash", 0, 12.0), row("cooperative", 0, 10.0), row("nash", 1, 9.0, hit=1), row("cooperative", 1, 10.0),
            row("nash", 2, 5.0)]                                # seed 2 has no partner: left out
    text, ratios = mod.table(rows)
    np.testing.assert_allclose(ratios[sid], [1.2, 0.9])
    assert f"| {sid} | `nash-nsb-all` | 2 | 10.5 | 10 | 1.050 | 1.050 (0.900 – 1.200) | 50% / 100% |" in text
    assert mod.figure(ratios, tmp_path / "poa.png").stat().st_size > 5_000


@pytest.mark.parametrize("formation", [fe.line(4), fe.get_scenario("Formation-Free-v0").formation])
def test_the_nash_summed_cost_form_and_the_open_loop_price_of_anarchy(formation):
    from formation_env.control.cooperative import nash_summed_cost, open_loop_price_of_anarchy

    game = _game(formation, T=3.0)
    X0, P0 = nash_summed_cost(game), cooperative_riccati(game)
    rng = np.random.default_rng(2)
    for _ in range(3):                                     # the form against the play's cost, by quadrature
        e0 = rng.normal(size=X0.shape[0])
        assert e0 @ X0 @ e0 == pytest.approx(_nash_costs(game, e0).sum(), rel=1e-6)
    worst, e_star = open_loop_price_of_anarchy(game)
    assert worst >= 1.0
    assert _nash_costs(game, e_star).sum() / _planner_cost(game, e_star) == pytest.approx(worst, rel=1e-6)
    ratios = [(e @ X0 @ e) / (e @ P0 @ e) for e in rng.normal(size=(200, X0.shape[0]))]
    assert max(ratios) <= worst * (1 + 1e-9)             # no initial error is worse

"""Baselines: the shared interface, the CBF filter's guarantees, the consensus loop's stability."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formation_env as fe
from baselines import CBFParams, CBFSafetyFilter, ConsensusAPFPolicy, NashCBFPolicy
from formation_env.suite.evaluate import Perturbation


@pytest.mark.parametrize("name", fe.control.default_policies())
def test_every_baseline_has_the_reference_interface(name):
    sc = fe.get_scenario("Formation-TwoObstaclesInLine-v0")
    env = fe.FormationVectorEnv(3, scenario=sc, reference_info=False)
    states, _ = env.reset(seed=0)
    policy = fe.make_policy(name, sc, 0)
    assert isinstance(policy, fe.Policy) and policy.name == name and policy.description
    policy.reset()
    u = policy(states)
    assert u.shape == (3, 10, 2) and np.all(np.isfinite(u)) and np.abs(u).max() <= sc.u_max
    assert policy(states[0]).shape == (10, 2)
    step = policy.act(states)
    assert isinstance(step, fe.PolicyStep) and step.safety_active.shape == (3, 10)
    assert step.u_nominal.shape == (3, 10, 2) and step.saturated.shape == (3, 10)
    with pytest.raises(fe.ShapeError):
        policy(states[:, :-1])
    with pytest.raises(ValueError, match="finite"):
        policy(np.full_like(states, np.nan))


def test_reference_configurations_set_the_thesis_safety_radius():
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    r = np.array([1.5, 0.4])
    np.testing.assert_array_equal(fe.make_policy("nash-nsb-leader-3r", sc).safety_radius(r), 3 * r)
    np.testing.assert_array_equal(fe.make_policy("nash-nsb-leader-r", sc).safety_radius(r), r)
    np.testing.assert_array_equal(fe.make_policy("nash-nsb-all", sc).safety_radius(r), r + 0.6)
    assert fe.make_policy("nash-nsb-all", sc).avoid == "all" and fe.make_policy("nash", sc).avoid == "none"
    assert fe.make_policy("nash", sc).safety_radius(r) is None
    with pytest.raises(fe.UnknownPolicyError, match="nash-nsb-leader-3r"):
        fe.make_policy("nash-nsb-leader-3", sc)


def test_random_policy_repeats_after_reset_and_stays_in_bounds():
    sc = fe.get_scenario("Formation-Free-v0")
    pol = fe.make_policy("random", sc, 7)
    s = np.zeros((2, fe.StateLayout(10, 2, 0).dim))
    a = pol(s)
    pol.reset()
    np.testing.assert_array_equal(pol(s), a)
    assert np.abs(a).max() <= sc.u_max and np.abs(a).max() > 0.5 * sc.u_max


def test_consensus_loop_is_stable_and_converges_without_obstacles():
    sc = fe.get_scenario("Formation-Free-v0")
    pol = ConsensusAPFPolicy(sc)
    # degree-normalised Laplacian plus pinning: real eigenvalues in (0, 2] (similar to a symmetric matrix)
    mu = np.linalg.eigvals(pol._M)
    assert np.all(np.abs(mu.imag) < 1e-9) and mu.real.min() > 0 and mu.real.max() <= 2 + 1e-12
    res = fe.simulate(sc, pol, seed=0)
    m = res.metrics
    # its slowest mode (the pinned leader's pull through the graph) is slow, but it converges
    assert m["formation_error_final"] < 0.03 * m["formation_error_peak"] and m["tracking_error_rms"] < 1.0


def test_cbf_meets_every_barrier_it_keeps():
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    filt = CBFSafetyFilter(sc)
    rng = np.random.default_rng(3)
    p = sc.formation.offsets + np.array([13.0, 0.0]) + rng.normal(scale=0.05, size=(10, 2))
    v = np.tile([1.5, 0.0], (10, 1))
    ob = [np.array([[15.0, -0.3]]), np.zeros((1, 2)), np.array([1.5]), np.array([True])]
    u_nom = np.tile([5.0, 0.0], (10, 1))                    # straight at the obstacle
    u, slack = filt.filter(p, v, *ob, u_nom)
    rows = filt.barriers(p, v, *ob)
    assert rows and slack < 1e-6
    for i, j, n, b in rows:
        a_rel = u[i] - (u[-j - 1] if j < 0 else 0.0)
        assert n @ a_rel >= b - 1e-5
    assert np.abs(u).max() <= sc.u_max
    # far from everything, the filter returns the nominal command
    far = filt.filter(p - 30.0, v * 0, *ob, 0.1 * u_nom)
    np.testing.assert_allclose(far[0], 0.1 * u_nom, atol=1e-8)


def _static_state(x=11.0, seed=None):
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    p = sc.formation.offsets + np.array([x, 0.0])
    if seed is not None:
        p = p + np.random.default_rng(seed).normal(scale=0.3, size=p.shape)
    v = np.tile([1.0, 0.0], (10, 1))
    ob = [np.array([[15.0, -0.3]]), np.zeros((1, 2)), np.array([1.5]), np.array([True])]
    return sc, p, v, ob


def test_cbf_returns_a_nominal_that_meets_every_barrier_as_the_qp_would():
    """No QP where the nominal is feasible: the QP, solved anyway, returns that nominal."""
    sc, p, v, ob = _static_state()
    filt = CBFSafetyFilter(sc)
    u_nom = np.tile([-0.5, 0.2], (10, 1))                   # braking, off to one side: meets them all
    i, j, n, b = filt._barrier_arrays(p, v, *ob)
    assert b.size > 0                                        # barriers there, none binding
    u, slack = filt.filter(p, v, *ob, u_nom)
    assert slack == 0.0
    np.testing.assert_array_equal(u, u_nom)
    x, slack = filt._project(i, j, n, b, u_nom)
    assert slack == 0.0
    np.testing.assert_allclose(x, u_nom, atol=1e-12)


def test_cbf_qp_is_the_closed_form_projection_onto_one_half_plane():
    """One vehicle, one binding barrier, the box inactive: ``a = a_nom + (b - n^T a_nom) n``."""
    filt = CBFSafetyFilter(fe.get_scenario("Formation-Free-v0"))
    n = np.array([[0.6, -0.8]])
    a_nom = np.array([[0.3, 0.4]])
    u, slack = filt._project(np.array([0]), np.array([0]), n, np.array([1.0]), a_nom)
    np.testing.assert_allclose(u[0], a_nom[0] + (1.0 - n[0] @ a_nom[0]) * n[0], atol=1e-13)
    assert slack == 0.0


def test_cbf_slack_qp_has_its_closed_form_when_the_box_cannot_meet_a_barrier():
    """``n = e_x``, ``b = 2 u_max``: the box holds ``a_x = u_max``, the slack takes the rest."""
    sc = fe.get_scenario("Formation-Free-v0")
    filt = CBFSafetyFilter(sc)
    lim = sc.u_max
    u, slack = filt._project(np.array([0]), np.array([0]), np.array([[1.0, 0.0]]), np.array([2 * lim]),
                             np.array([[0.0, 0.5]]))
    np.testing.assert_allclose(u[0], [lim, 0.5], atol=1e-12)
    assert slack == pytest.approx(lim, abs=1e-9)


def _kkt_residual(filt, i, j, n, b, a_nom, u, tol=1e-9):
    """Largest KKT residual of ``u``: feasibility, and stationarity with multipliers >= 0 found
    by NNLS on the constraints active at ``u`` (an optimality certificate independent of DAQP)."""
    from scipy.optimize import nnls

    (N, m), lim = a_nom.shape, filt.scenario.u_max
    A = np.zeros((b.size, N * m))
    for r in range(b.size):
        A[r, m * i[r]:m * i[r] + m] = n[r]
        if j[r] < 0:
            A[r, m * (-j[r] - 1):m * (-j[r] - 1) + m] = -n[r]
    x = u.ravel()
    infeasible = max(np.max(b - A @ x, initial=0.0), np.max(np.abs(x) - lim, initial=0.0))
    active = [A[r] for r in np.flatnonzero(A @ x - b <= tol)]                 # grad of A x >= b
    active += [-np.eye(N * m)[k] * np.sign(x[k]) for k in np.flatnonzero(np.abs(x) >= lim - tol)]
    if not active:
        return max(infeasible, np.abs(x - a_nom.ravel()).max())
    _, stationarity = nnls(np.array(active).T, x - a_nom.ravel())           # x - a_nom = sum lam_k g_k
    return max(infeasible, stationarity)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), x=st.floats(11.5, 14.0), push=st.floats(0.5, 5.0))
def test_cbf_qp_solution_meets_the_kkt_conditions(seed, x, push):
    """Teams jostled near the obstacle, driven at it: DAQP's answer is the QP's optimum."""
    sc, p, v, ob = _static_state(x, seed)
    filt = CBFSafetyFilter(sc)
    u_nom = np.tile([push, 0.0], (10, 1)) + np.random.default_rng(seed).normal(size=(10, 2))
    i, j, n, b = filt._barrier_arrays(p, v, *ob)
    u, slack = filt.filter(p, v, *ob, u_nom)
    if slack == 0.0:
        assert _kkt_residual(filt, i, j, n, b, np.clip(u_nom, -sc.u_max, sc.u_max), u) < 1e-8


def test_cbf_rows_of_a_batch_equal_the_rows_alone():
    sc, p, v, ob = _static_state(12.5)
    filt = CBFSafetyFilter(sc)
    rng = np.random.default_rng(0)
    P = p + rng.normal(scale=0.3, size=(6, *p.shape))
    V = v + rng.normal(scale=0.5, size=(6, *v.shape))
    U = rng.normal(scale=3.0, size=(6, *p.shape))
    obs = [np.repeat(o[None], 6, axis=0) for o in ob]
    obs[3][2] = False                                      # one row without its obstacle
    u, slack = filt.filter_rows(P, V, *obs, U)
    for r in range(6):
        ur, sr = filt.filter(P[r], V[r], *(o[r] for o in obs), U[r])
        np.testing.assert_array_equal(u[r], ur)
        assert slack[r] == sr
    assert np.any(np.abs(u - np.clip(U, -sc.u_max, sc.u_max)) > 1e-3)      # the filter acted


def test_cbf_stops_a_vehicle_short_of_an_obstacle_it_is_driven_into():
    sc = fe.Scenario(id="Formation-CBFWall-v0", formation=fe.Formation([[0.0, 0.0]], []),
                     reference=fe.StraightLine((0.0, 0.0), (2.0, 0.0)),
                     obstacles=(fe.Obstacle((10.0, 0.0), 1.0),), duration=15.0)
    res = fe.simulate(sc, NashCBFPolicy(sc, CBFParams(margin=0.1)), seed=0)
    clearance = np.linalg.norm(res.p[:, 0] - [10.0, 0.0], axis=-1) - 1.0 - sc.vehicle_radius
    assert clearance.min() > 0.0                             # never touches it, head-on
    assert clearance.min() < 0.2                             # and gets close: the filter is not idle


@pytest.mark.parametrize("sid", fe.scenarios.THESIS_SCENARIOS)
def test_cbf_filtered_controller_keeps_every_vehicle_out_of_every_obstacle(sid):
    base = fe.get_scenario(sid)
    for seed in (0, 1):
        sc = base if seed == 0 else Perturbation().apply(base, seed)
        m = fe.simulate(sc, NashCBFPolicy(sc), seed=seed).metrics
        assert m["obstacle_collisions"] == 0 and m["min_obstacle_clearance"] > 0, (sid, seed, m)
        assert m["vehicle_collisions"] == 0, (sid, seed, m)


def test_cbf_params_are_checked():
    with pytest.raises(ValueError, match="k0"):
        CBFParams(k0=0)
    with pytest.raises(TypeError, match="CBFParams"):
        CBFSafetyFilter(fe.get_scenario("Formation-Free-v0"), params={"k0": 1})

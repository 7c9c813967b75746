"""The reference policy: its linear law, batching, memory and bad input."""

import importlib.util

import numpy as np
import pytest

import formation_env as fe
from formation_env.sim.obstacles import at_time, stack


def random_states(sc, B, seed=0, t=None):
    rng = np.random.default_rng(seed)
    f = sc.formation
    N, m, K = f.n_vehicles, f.dim, sc.n_obstacle_slots
    lay = fe.StateLayout(N, m, K)
    tt = rng.uniform(0, 20, B) if t is None else np.full(B, t)
    p_d, v_d, a = sc.desired(tt)
    arr = stack(sc.obstacles, m)
    op, ov, pres = at_time(arr, tt)
    return lay.pack(p_d + rng.normal(scale=0.5, size=p_d.shape), v_d + rng.normal(scale=0.3, size=v_d.shape),
                    p_d, v_d, a, op, ov, np.broadcast_to(arr["radius"], pres.shape), pres, tt)


def test_nash_law_is_u_ref_minus_K_e():
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    pol = fe.NashNSBBCPolicy(sc, avoid="none", saturate=False)
    K = pol.gain
    N, m = 10, 2
    assert K.shape == (N * m, 2 * N * m)
    s = random_states(sc, 5)
    parts = pol.layout.unpack(s)
    z = s[:, :2 * N * m]
    zd = s[:, 2 * N * m:4 * N * m]
    want = parts["a_ref"][:, None, :] - ((z - zd) @ K.T).reshape(5, N, m)
    np.testing.assert_allclose(pol(s), want, atol=1e-12)
    # the gain is the game's: R_ii^-1 B_i^T H_i(0) on the full state
    _, Bf, _, _, _ = pol.game.full_matrices()
    H0 = pol.game.solve().H0
    full = np.vstack([Bf[i].T @ np.kron(H0[i], np.eye(m)) for i in range(N)])
    np.testing.assert_allclose(K, full, atol=1e-12)


@pytest.mark.parametrize("avoid", ["all", "leader", "none"])
def test_batched_equals_one_at_a_time(avoid):
    sc = fe.get_scenario("Formation-TwoObstaclesInLine-v0")
    s = random_states(sc, 6, seed=3)
    batched = fe.NashNSBBCPolicy(sc, avoid=avoid)(s)
    single = np.stack([fe.NashNSBBCPolicy(sc, avoid=avoid)(row) for row in s])
    assert batched.shape == (6, 10, 2) and single.shape == (6, 10, 2)
    np.testing.assert_allclose(batched, single, atol=1e-12)


def test_calls_are_idempotent_and_time_restarts_memory():
    sc = fe.get_scenario("Formation-StaticObstacleLeader-v0")
    pol = fe.NashNSBBCPolicy(sc)
    r1 = fe.simulate(sc, pol, seed=0)
    r2 = fe.simulate(sc, pol, seed=0)          # time goes back to 0: memory restarts
    np.testing.assert_array_equal(r1.p, r2.p)
    s = random_states(sc, 1, t=12.0)
    assert np.array_equal(pol(s), pol(s))


def test_saturation_is_reported():
    sc = fe.get_scenario("Formation-Free-v0", u_max=0.2)
    res = fe.simulate(sc, fe.NashNSBBCPolicy(sc), seed=0)
    assert np.abs(res.u).max() <= 0.2 + 1e-12
    assert res.metrics["saturation_share"] > 0


def test_bad_input():
    sc = fe.get_scenario("Formation-MovingObstacle-v0")
    pol = fe.NashNSBBCPolicy(sc)
    s = random_states(sc, 2)
    s[1, 3] = np.nan
    with pytest.raises(ValueError, match=r"nan at entry 3 \(z.v_0.y\) of batch row 1"):
        pol(s)
    with pytest.raises(ValueError, match=r"shape \(89,\) or \(B, 89\)"):
        pol(np.zeros(10))
    with pytest.raises(ValueError, match="avoid"):
        fe.NashNSBBCPolicy(sc, avoid="some")
    with pytest.raises(TypeError, match="unexpected keyword"):
        fe.NashNSBBCPolicy(sc, avoidance="all")
    with pytest.raises(TypeError, match="NSBParams"):
        fe.NashNSBBCPolicy(sc, nsb={"k_p": 1})


@pytest.mark.parametrize("change,radius", [(dict(dt=1.0), 3.39), (dict(dt=2.0), 10.9),
                                           (dict(control_weight=0.01), 1.91)])
def test_an_unstable_sampled_loop_is_refused_unless_asked_for(change, radius):
    sc = fe.get_scenario("Formation-Free-v0", **change)
    with pytest.raises(fe.UnstableSamplingError, match=rf"spectral radius {radius}.*stable for dt below"):
        fe.NashNSBBCPolicy(sc)
    with pytest.raises(fe.UnstableSamplingError):
        fe.make_policy("nash-cbf", sc) if importlib.util.find_spec("daqp") else fe.make_policy("nash", sc)
    pol = fe.NashNSBBCPolicy(sc, params=fe.NashNSBParams(allow_unstable=True, avoid="none"))  # the opt-out
    game = pol.game
    best = game.largest_stable_dt(sc.dt)
    assert game.stability(0.999 * best)["sampled_stable"] and not game.stability(1.001 * best)["sampled_stable"]
    # and the Nash loop is unstable indeed: the team drifts apart or sits at the actuator bound
    m = fe.simulate(sc, pol).metrics
    assert m["formation_error_final"] > 1.0 or m["saturation_share"] > 0.5

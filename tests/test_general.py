"""Beyond the thesis: m = 3, curved references, other formations, and properties of the core."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import formation_env as fe
from formation_env.sim.dynamics import step


@settings(max_examples=50, deadline=None)
@given(dt1=st.floats(1e-3, 2.0), dt2=st.floats(1e-3, 2.0), seed=st.integers(0, 2**31))
def test_zoh_steps_compose(dt1, dt2, seed):
    p, v, a = np.random.default_rng(seed).normal(size=(3, 2, 4, 3))
    p1, v1 = step(*step(p, v, a, dt1), a, dt2)
    p2, v2 = step(p, v, a, dt1 + dt2)
    np.testing.assert_allclose(p1, p2, atol=1e-9 * (1 + abs(p2).max()))
    np.testing.assert_allclose(v1, v2, atol=1e-9 * (1 + abs(v2).max()))


@settings(max_examples=25, deadline=None)
@given(shift=st.tuples(st.floats(-50, 50), st.floats(-50, 50)), seed=st.integers(0, 2**31))
def test_nash_command_is_translation_invariant(shift, seed):
    # shifting the team, its slots and the obstacles together changes nothing
    sc = fe.get_scenario("Formation-TwoObstaclesInLine-v0")
    lay = fe.StateLayout(10, 2, 2)
    rng = np.random.default_rng(seed)
    p_d, v_d, a = sc.desired(np.array([7.0]))
    parts = dict(p=p_d + rng.normal(scale=0.4, size=p_d.shape), v=v_d, p_d=p_d, v_d=v_d, a_ref=a,
                 obs_p=np.array([[[9.0, 0.3], [24.0, -0.5]]]), obs_v=np.zeros((1, 2, 2)),
                 obs_r=np.array([[0.7, 0.7]]), obs_present=np.ones((1, 2), bool), t=np.array([7.0]))
    s0 = lay.pack(**parts)
    moved = dict(parts, p=parts["p"] + shift, p_d=parts["p_d"] + shift, obs_p=parts["obs_p"] + shift)
    s1 = lay.pack(**moved)
    for avoid in ("all", "none"):
        np.testing.assert_allclose(fe.NashNSBBCPolicy(sc, avoid=avoid)(s0), fe.NashNSBBCPolicy(sc, avoid=avoid)(s1),
                                   atol=1e-8)


def test_three_dimensional_team_avoids_spheres():
    sc = fe.Scenario(id="Formation-Test3D-v0", formation=fe.triangle(3, m=3),
                     reference=fe.StraightLine((0, 0, 0), (1, 0, 0)),
                     obstacles=(fe.Obstacle((12, 0.2, 0.1), 0.6), fe.Obstacle((25, -5, 0), 0.5, (0, 0.5, 0))))
    res = fe.simulate(sc, fe.NashNSBBCPolicy(sc, avoid="all"))
    assert res.p.shape == (401, 6, 3)
    assert res.metrics["obstacle_collisions"] == 0 and res.metrics["formation_error_final"] < 0.01
    assert fe.simulate(sc, fe.NashNSBBCPolicy(sc, avoid="none")).metrics["obstacle_collisions"] > 0


def test_curved_references_are_tracked_with_feed_forward():
    sc = fe.Scenario(id="Formation-Circle-v0", formation=fe.wedge(2), reference=fe.Circle((0, 0), 10.0, 1.0),
                     init_noise=0.5, duration=60.0)
    res = fe.simulate(sc, fe.NashNSBBCPolicy(sc), seed=3)
    assert np.linalg.norm(res.p[-1] - res.p_d[-1], axis=-1).max() < 0.01
    # started on the slots, a waypoint path is followed up to the sample-and-hold of a_ref
    sc = fe.Scenario(id="Formation-Wp-v0", formation=fe.grid(2, 3),
                     reference=fe.Waypoints([(0, 0), (10, 0), (15, 8), (30, 8)], 1.0), duration=50.0)
    res = fe.simulate(sc, fe.NashNSBBCPolicy(sc))
    assert np.abs(res.p - res.p_d).max() < 0.02
    # without the feed-forward the team would lag the bend by far more
    names = fe.StateLayout(6, 2, 0).names()
    a_ref = [names.index("a_ref.x"), names.index("a_ref.y")]
    policy = fe.NashNSBBCPolicy(sc)

    def without_feed_forward(state):
        state = state.copy()
        state[:, a_ref] = 0.0
        return policy(state)

    no_ff = fe.simulate(sc, without_feed_forward)
    assert np.abs(no_ff.p - no_ff.p_d).max() > 0.05

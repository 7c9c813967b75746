"""The smooth obstacle layer (the default): closed forms, a second solver, continuity, safety, escapes."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

import formation_env as fe
from formation_env import NSBParams
from formation_env.control.nsb import nsb_command
from formation_env.control.nsb_smooth import _solve
from formation_env.scenarios import THESIS_SCENARIOS
from formation_env.sim.dynamics import step

P = NSBParams()
W = P.obstacle_weight


def command(p, v, u, obs, d, obs_v=None, side=None, params=P, vehicle_distance=None):
    """The layer on one batch row: p, v, u (N, 2); obs (K, 2); d (K,)."""
    p, v, u, obs = (np.asarray(x, float)[None] for x in (p, v, u, obs))
    N, K = p.shape[1], obs.shape[1]
    T = K + (N if vehicle_distance is not None else 0)
    obs_v = np.zeros_like(obs) if obs_v is None else np.asarray(obs_v, float)[None]
    side = np.zeros((1, N, T)) if side is None else side
    a, act, sd = nsb_command(p, v, u, obs, obs_v, np.ones((1, K), bool), np.asarray(d, float)[None],
                             np.zeros((1, N, T), bool), side, params, vehicle_distance=vehicle_distance)
    return a[0], act[0], sd


def bound(p, v, obs, d, obs_v=(0.0, 0.0)):
    """The least radial acceleration the barrier allows, written out from the task (module docstring)."""
    q, qd = np.subtract(p, obs), np.subtract(v, obs_v)
    sig = np.linalg.norm(q)
    r = q / sig
    sig_d = r @ qd
    return r, P.k_p * (d - sig) - P.k_d * sig_d - (qd @ qd - sig_d ** 2) / sig


def test_one_broken_constraint_is_the_nsb_command_up_to_the_penalty():
    p, v, obs, d = np.array([0.0, -1.5]), np.array([0.5, 0.8]), np.zeros(2), 2.0
    u = np.array([1.0, 1.0])
    r, b = bound(p, v, obs, d)
    assert b > r @ u                                        # the nominal breaks it
    plain = NSBParams(min_slide=0.0)
    a, act, _ = command([p], [v], [u], [obs], [d], params=plain)
    assert act[0, 0]
    short = (b - r @ u) / (1 + W)                           # the penalty leaves this much
    assert r @ a[0] == pytest.approx(b - short, rel=1e-9)
    N = np.eye(2) - np.outer(r, r)
    np.testing.assert_allclose(N @ a[0], N @ u, atol=1e-12)  # tangential part: the nominal's
    # with the push: the tangential part grows by min_slide x the shortfall of the nominal
    a2, _, side = command([p], [v], [u], [obs], [d])
    t = np.array([-r[1], r[0]]) * side[0, 0, 0]
    assert t @ (a2[0] - a[0]) == pytest.approx(P.min_slide * (b - r @ u), rel=1e-6)


def test_met_constraints_leave_the_command_alone():
    a, act, _ = command([(0, 0)], [(1, 0)], [(0.3, -0.2)], [(10, 0)], [2.0])
    assert not act.any() and np.array_equal(a[0], (0.3, -0.2))
    a, act, _ = command([(0, -1.5)], [(0, 0)], [(0, -20.0)], [(0, 0)], [2.0])   # inside, but pushing out
    assert not act.any() and np.array_equal(a[0], (0, -20))


def _objective(x, u0, r_o, b_o, r_v, b_v, D, params):
    """The team QP's objective written from the module docstring, for a general-purpose minimiser."""
    a = x.reshape(u0.shape)
    gap_o = np.maximum(b_o - np.einsum("nkm,nm->nk", r_o, a), 0.0)
    gap_o = np.where(np.isfinite(b_o), gap_o, 0.0)
    gap_v = np.maximum(b_v - np.einsum("pm,pm->p", r_v, (a.T @ D).T), 0.0)
    return 0.5 * (np.sum((a - u0) ** 2) + params.obstacle_weight * np.sum(gap_o ** 2)
                  + params.vehicle_weight * np.sum(gap_v ** 2))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2 ** 31 - 1), st.integers(2, 5), st.integers(1, 3))
def test_the_team_qp_agrees_with_a_general_minimiser(seed, N, K):
    rng = np.random.default_rng(seed)
    params = NSBParams(obstacle_weight=float(rng.choice([10.0, 1e2, 1e3])),
                       vehicle_weight=float(rng.choice([1.0, 10.0])))
    u0 = rng.normal(0, 2, (N, 2))
    unit = lambda x: x / np.linalg.norm(x, axis=-1, keepdims=True)  # noqa: E731
    r_o = unit(rng.normal(size=(N, K, 2)))
    b_o = rng.normal(0, 2, (N, K))
    b_o[rng.random((N, K)) < 0.2] = -np.inf                       # absent obstacles
    I, J = np.triu_indices(N, 1)
    D = np.zeros((N, len(I)))                                       # a @ D = a_i - a_j, written apart
    D[I, np.arange(len(I))], D[J, np.arange(len(I))] = 1.0, -1.0
    r_v = unit(rng.normal(size=(D.shape[1], 2)))
    b_v = rng.normal(0, 2, D.shape[1])
    weight_o = np.full(K, params.obstacle_weight)
    a, _, _ = _solve(u0[None], r_o[None], b_o[None], weight_o, r_v[None], b_v[None], (I, J), params)
    ref = minimize(_objective, u0.ravel(), args=(u0, r_o, b_o, r_v, b_v, D, params), method="BFGS",
                   options=dict(gtol=1e-10, maxiter=5000))
    assert _objective(a[0].ravel(), u0, r_o, b_o, r_v, b_v, D, params) <= ref.fun + 1e-9 * (1 + abs(ref.fun))
    np.testing.assert_allclose(a[0].ravel(), ref.x, atol=1e-4 * (1 + np.abs(ref.x).max()))


def test_the_command_is_continuous_across_activation_and_release():
    # one vehicle swept across the circle's neighbourhood in 4,000 small steps: the command
    # changes in proportion to the step, with no jump where the constraint takes charge or lets go
    obs, d, v, u = np.zeros(2), 1.5, np.array([1.0, 0.0]), np.array([0.5, 0.2])
    xs = np.linspace(-4.0, 1.0, 4001)
    path = np.stack([xs, np.full_like(xs, -0.9)], axis=1)
    side = np.zeros((1, 1, 1))
    cmds, flags = [], []
    for p in path:
        a, act, side = command([p], [v], [u], [obs], [d], side=side)
        cmds.append(a[0])
        flags.append(act[0, 0])
    cmds, flags = np.array(cmds), np.array(flags)
    assert flags.any() and not flags[0] and not flags[-1]           # it took charge and let go
    steps = np.linalg.norm(np.diff(cmds, axis=0), axis=1)
    dx = xs[1] - xs[0]
    assert steps.max() < 30 * dx                                     # Lipschitz: about 0.04 m/s^2 per step
    # the switched layer jumps there instead
    side_s, act_s, jumps = np.zeros((1, 1, 1)), np.zeros((1, 1, 1), bool), []
    prev = None
    for p in path:
        a, act_s, side_s = nsb_command(p[None, None], v[None, None], u[None, None], obs[None, None],
                                       np.zeros((1, 1, 2)), np.ones((1, 1), bool), np.full((1, 1), d),
                                       act_s, side_s, NSBParams(activation="switched"))
        if prev is not None:
            jumps.append(np.linalg.norm(a[0, 0] - prev))
        prev = a[0, 0]
    assert max(jumps) > 100 * steps.max()


def _run(p0, v0, goal, obs, d, T=30.0, dt=0.05, params=P, obs_v=(0.0, 0.0)):
    """A point vehicle with a PD nominal toward ``goal`` (None: coasting) among static or moving obstacles."""
    obs0 = np.atleast_2d(np.asarray(obs, float))
    ov = np.broadcast_to(np.asarray(obs_v, float), obs0.shape)
    K = obs0.shape[0]
    p, v = np.array([[p0]], float), np.array([[v0]], float)
    act, side = np.zeros((1, 1, K), bool), np.zeros((1, 1, K))
    least = np.inf
    for k in range(int(T / dt)):
        o = obs0 + ov * k * dt
        u = np.zeros_like(p) if goal is None else 1.0 * (np.array(goal) - p) - 2.0 * v
        a, act, side = nsb_command(p, v, u, o[None], ov[None], np.ones((1, K), bool), np.full((1, K), d),
                                   act, side, params)
        least = min(least, np.linalg.norm(p[0, 0] - o, axis=1).min())
        p, v = step(p, v, a, dt)
    return p[0, 0], least


@pytest.mark.parametrize("speed", [1.0, 3.0, 6.0])
def test_a_vehicle_coasting_head_on_stops_outside_the_circle_at_any_speed(speed):
    # the barrier h'' + k_d h' + k_p h >= 0 with k_d^2 = 4 k_p: h stays positive, no look-ahead needed
    _, least = _run((-8.0, 0.0), (speed, 0.0), None, (0.0, 0.0), 1.0, T=6.0, dt=0.002)
    assert least > 1.0 - 1e-3


def test_head_on_deadlock_is_escaped_and_stalls_without_the_push():
    end, least = _run((0, 0), (0, 0), (10, 0), (5, 0), 1.5)
    assert np.linalg.norm(end - (10, 0)) < 0.1 and least > 1.5 - 0.01
    stuck, _ = _run((0, 0), (0, 0), (10, 0), (5, 0), 1.5, params=NSBParams(min_slide=0.0))
    assert np.linalg.norm(stuck - (10, 0)) > 5


def test_the_team_goes_round_two_overlapping_circles():
    # the goal straight behind the wedge between two circles that overlap: the push turns the
    # same way about the pair's centre, so the vehicle leaves the wedge and goes round both
    end, least = _run((0, 0), (0, 0), (10, 0), [(5.0, 0.7), (5.0, -0.7)], 1.2, T=40.0)
    assert np.linalg.norm(end - (10, 0)) < 0.1 and least > 1.2 - 0.01


def test_without_the_enclosing_circle_the_wedge_holds_the_vehicle():
    end, _ = _run((0, 0), (0, 0), (10, 0), [(5.0, 0.7), (5.0, -0.7)], 1.2, T=40.0,
                  params=NSBParams(enclose_clusters=False))
    assert np.linalg.norm(end - (10, 0)) > 5


def test_a_gap_narrower_than_cluster_gap_is_gone_round_not_through():
    # safety circles 0.3 m apart across the path: too narrow for a formation, so round both
    def crossing(params):
        p, v = np.array([[[0.0, 0.0]]]), np.zeros((1, 1, 2))
        obs = np.array([[[5.0, 1.35], [5.0, -1.35]]])
        act, side, ys = np.zeros((1, 1, 2), bool), np.zeros((1, 1, 2)), []
        for _ in range(800):
            u = 1.0 * (np.array([10.0, 0.0]) - p) - 2.0 * v
            a, act, side = nsb_command(p, v, u, obs, np.zeros_like(obs), np.ones((1, 2), bool),
                                       np.full((1, 2), 1.2), act, side, params)
            if abs(p[0, 0, 0] - 5.0) < 0.1:
                ys.append(abs(p[0, 0, 1]))
            p, v = step(p, v, a, 0.05)
        return min(ys), np.linalg.norm(p[0, 0] - (10, 0))

    around, end = crossing(P)
    assert around > 1.35 + 1.2 - 0.01 and end < 0.1        # outside both circles where it passes
    through, _ = crossing(NSBParams(cluster_gap=0.0))
    assert through < 0.15                                   # with no slack it takes the gap


def test_clusters_chain_and_their_circle_encloses_every_member():
    from formation_env.control.nsb_smooth import _clusters
    # 0-1 overlap, 1-2 overlap, 3 alone far away, 4 absent
    obs = np.array([[[0.0, 0.0], [1.5, 0.0], [3.0, 0.5], [20.0, 0.0], [1.0, 1.0]]])
    d = np.array([[1.0, 1.0, 1.0, 1.0, 1.0]])
    present = np.array([[True, True, True, True, False]])
    centre, _, radius, root, member = _clusters(obs, np.zeros_like(obs), d, present)   # no slack
    assert member[0].tolist() == [True, True, True, False, False]
    assert root[0].tolist() == [True, False, False, False, False]
    reach = np.linalg.norm(obs[0, :3] - centre[0, 0], axis=1) + 1.0
    assert radius[0, 0] == pytest.approx(reach.max())
    # a circle that only touches the enclosing circle joins the cluster (no new wedge)
    far = np.array([[[0.0, 0.0], [1.5, 0.0], [0.75, 2.6]]])     # 2.7 m from both centres: no overlap
    _, _, _, _, member = _clusters(far, np.zeros_like(far), np.ones((1, 3)), np.ones((1, 3), bool))
    assert member[0].all()


def test_the_team_keeps_one_side_of_a_cluster():
    # two overlapping circles (one cluster, its side kept in the root's slot 0); two vehicles at
    # rest west of it, driven east into it, one either side of the centre line. Alone, each would
    # turn its own way (the north one north: side -1 here; the south one +1)
    obs, d = [(5.0, 0.7), (5.0, -0.7)], [1.2, 1.2]
    p, v, u = [(3.0, 0.25), (3.0, -0.25)], np.zeros((2, 2)), [(3.0, 0.0), (3.0, 0.0)]
    _, _, alone = command(p, v, u, obs, d, params=NSBParams(team_sides=False))
    assert alone[0, :, 0].tolist() == [-1.0, 1.0]
    # the north one already keeps +1: the south one takes it too, instead of pushing into it
    kept = np.zeros((1, 2, 2))
    kept[0, 0, 0] = 1.0
    _, _, team = command(p, v, u, obs, d, side=kept)
    assert team[0, :, 0].tolist() == [1.0, 1.0]
    _, _, split = command(p, v, u, obs, d, side=kept, params=NSBParams(team_sides=False))
    assert split[0, :, 0].tolist() == [1.0, 1.0] and alone[0, 1, 0] == 1.0   # (its own choice agrees)
    kept[0, 0, 0] = -1.0
    _, _, team = command(p, v, u, obs, d, side=kept)
    assert team[0, :, 0].tolist() == [-1.0, -1.0]
    _, _, split = command(p, v, u, obs, d, side=kept, params=NSBParams(team_sides=False))
    assert split[0, :, 0].tolist() == [-1.0, 1.0]
    # nobody keeps one yet: a tie of votes goes to +1, for both
    _, _, fresh = command(p, v, u, obs, d)
    assert fresh[0, :, 0].tolist() == [1.0, 1.0]


def test_split_round_a_cluster_two_vehicles_stall_each_other():
    # a dense random field where two neighbours went round a moving cluster on opposite sides and
    # pressed into each other for 16 s (the safety runs' Dense6 seed 851, before team sides)
    from formation_env.suite.episode import Perturbation, run_episode

    base = fe.get_scenario("Formation-RandomObstacles-v0")
    dense = dataclasses.replace(base, random_obstacles=fe.RandomObstacles(count=6, gap=1.0))

    def final(params):
        row, _ = run_episode("x", lambda sc, s: fe.NashNSBBCPolicy(sc, params=params), base.id, 851,
                             Perturbation(), scenario=dense)
        assert row["obstacle_collisions"] == 0 and row["vehicle_collisions"] == 0
        return row["formation_error_final"]

    default = fe.NashNSBParams()
    assert final(default) < 0.05
    split = dataclasses.replace(default, nsb=dataclasses.replace(default.nsb, team_sides=False))
    assert final(split) > 1.0


def test_a_moving_obstacle_is_kept_at_its_distance():
    _, least = _run((0, 0.2), (0, 0), (0, 0.2), (8, 0), 1.5, T=12.0, obs_v=(-1.5, 0.0))
    assert least > 1.5 - 0.01


def test_two_vehicles_head_on_keep_their_distance_and_share_the_work():
    # two vehicles driving at each other; one of them pinned (its nominal holds it in place hard)
    p = np.array([[-3.0, 0.05], [3.0, -0.05]])
    v = np.array([[1.0, 0.0], [-1.0, 0.0]])
    dt, least = 0.01, np.inf
    side = np.zeros((1, 2, 2))
    for _ in range(800):
        u = np.array([[0.0, 0.0], [0.0, 0.0]])
        a, _, side = command(p, v, u, np.zeros((0, 2)), np.zeros(0), side=side, vehicle_distance=0.5)
        least = min(least, np.linalg.norm(p[0] - p[1]))
        p, v = step(p, v, a, dt)
    assert 0.5 - 0.01 < least < 0.6
    np.testing.assert_allclose(v[0], -v[1], atol=1e-9)            # symmetric: half each


def test_bad_weights_are_refused():
    for kw in (dict(obstacle_weight=0.0), dict(vehicle_weight=-1.0), dict(activation="soft"), dict(cluster_gap=-0.1)):
        with pytest.raises(ValueError, match=next(iter(kw))):
            NSBParams(**kw)


@pytest.fixture(scope="module")
def thesis_runs():
    out = {}
    for sid in THESIS_SCENARIOS:
        sc = fe.get_scenario(sid)
        out[sid] = fe.simulate(sc, fe.make_policy(sc.reference_policy, sc))
    return out


def test_the_default_keeps_its_promises_on_the_thesis_scenarios(thesis_runs):
    for sid, res in thesis_runs.items():
        m = res.metrics
        assert m["max_command_jump"] <= 2.0, sid                  # m/s^2 between steps, after the first second
        # the leader-only figures touch, as the thesis's do
        if fe.get_scenario(sid).reference_policy == "nash-nsb-all":
            assert m["obstacle_collisions"] == 0 and m["vehicle_collisions"] == 0, sid
            assert m["formation_error_final"] < 0.05, sid
            assert m["min_vehicle_clearance"] + 2 * res.scenario.vehicle_radius > 0.48, sid


def test_no_obstacle_task_reactivates_within_a_second_on_the_thesis_scenarios(thesis_runs):
    from formation_env.sim.metrics import reactivations

    for sid, res in thesis_runs.items():
        K = res.obs_r.shape[0]
        np.testing.assert_array_equal(res.task_active.any(axis=2), res.safety_active)
        assert reactivations(res.task_active[:, :, :K], res.t) == 0, sid
        # what remains are pairs of vehicles, met by one constraint and so flagged on both
        assert res.metrics["reactivations"] % 2 == 0, sid


def test_the_pairs_that_reactivate_bind_only_through_the_layers_own_moves(thesis_runs):
    """README: every pair that re-activates within 1 s is one the Nash commands alone keep apart.

    At every step such a pair binds, the Nash commands meet its constraint (``r^T (u_i - u_j) >=
    b``, the barrier of ``_task`` for the vehicles' distance): it binds only because the layer moves
    one of the two towards the other, for an obstacle or for another pair.
    """
    from formation_env.sim.metrics import reactivations

    params = fe.NASH_NSB_PRESETS["nash-nsb-all"]
    k_p, k_d, d = params.nsb.k_p, params.nsb.k_d, params.vehicle_safety_distance
    found = []
    for sid, res in thesis_runs.items():
        if fe.get_scenario(sid).reference_policy != "nash-nsb-all":
            continue
        K, S, N = res.obs_r.shape[0], res.u.shape[0], res.p.shape[1]
        for i in range(N):
            for j in range(i + 1, N):
                on = res.task_active[:, i, K + j]
                if not reactivations(on[:, None], res.t):
                    continue
                q, qd = res.p[:S, i] - res.p[:S, j], res.v[:S, i] - res.v[:S, j]
                sigma = np.linalg.norm(q, axis=1)
                r = q / sigma[:, None]
                sigma_d = np.sum(r * qd, axis=1)
                b = k_p * (d - sigma) - k_d * sigma_d - (np.sum(qd * qd, axis=1) - sigma_d ** 2) / sigma
                slack = np.sum(r * (res.u_nominal[:, i] - res.u_nominal[:, j]), axis=1) - b
                applied = np.sum(r * (res.u[:, i] - res.u[:, j]), axis=1) - b
                found.append((sid, i, j, slack[on].min()))
                assert slack[on].min() > 0.5, (sid, i, j)        # the Nash commands keep them apart
                assert applied[on].max() < 0.0, (sid, i, j)      # and the applied ones press them together
    assert len(found) == 4, found                                # the README's four pairs


def test_the_switched_layer_jumps_where_the_default_does_not():
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    params = fe.NashNSBParams(nsb=NSBParams(activation="switched"))
    m = fe.simulate(sc, fe.NashNSBBCPolicy(sc, params=params)).metrics
    assert m["max_command_jump"] > 5.0


def test_barrier_gains_are_critically_damped_by_default():
    assert P.k_d ** 2 >= 4 * P.k_p - 1e-12 and math.isclose(P.k_d ** 2, 4 * P.k_p)

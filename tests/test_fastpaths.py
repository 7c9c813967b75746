"""Each fast path of the core against its plain version, on both sides of every switch."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import formation_env as fe
from formation_env.compiled import costs as kernels
from formation_env.compiled import jit, layout
from formation_env.sim import fastpaths
from formation_env.sim.core import BatchCore


@pytest.mark.parametrize("B", [1, 7, fastpaths.EDGE_PRODUCT_MAX_ROWS, fastpaths.EDGE_PRODUCT_MAX_ROWS + 1, 300])
@pytest.mark.parametrize("formation", [fe.triangle(4, 1.0), fe.line(3, 1.0), fe.grid(3, 4, 1.0)],
                         ids=["triangle", "line", "grid"])
def test_edge_costs_equal_the_edge_by_edge_sum(B, formation):
    f = formation
    rows = fastpaths.EdgeRows(f.edges, f.running_weights, f.leader, 5.0, f.n_vehicles)
    err = np.random.default_rng(B).normal(size=(B, f.n_vehicles, 2 * f.dim))
    fast, plain = rows.costs(err), rows.costs_plain(err)
    for a, b in zip(fast, plain, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    # a row's costs do not depend on the batch it is in (the fast path's order of additions)
    single = rows.costs(err[:1])
    np.testing.assert_array_equal(single[0], fast[0][:1])


def test_ordered_sum_is_the_sum_in_index_order():
    x = np.random.default_rng(0).normal(size=(5, 3, 11))
    want = np.zeros((5, 3))
    for j in range(11):
        want += x[..., j]
    np.testing.assert_array_equal(fastpaths.ordered_sum(x), want)
    np.testing.assert_array_equal(fastpaths.ordered_sum(x[..., :4]), x[..., :4].sum(axis=-1))


@pytest.mark.parametrize("m", [2, 3])
def test_nearest_vehicle_distance_equals_the_broadcast(m):
    p = np.random.default_rng(m).normal(size=(40, 9, m))
    np.testing.assert_allclose(fastpaths.nearest_vehicle_distance(p), fastpaths.nearest_vehicle_distance_plain(p),
                               rtol=1e-13)


def test_core_clearances_agree_across_the_pairwise_switch():
    """Small batches take the vehicle distances of the geometry, large ones the loop: the same values."""
    sc = fe.get_scenario("Formation-TwoObstaclesInLine-v0", init_noise=0.3)
    B_small = fastpaths.PAIRWISE_MAX_VEHICLES // 10          # B N at the limit: the geometry's distances
    small, large = BatchCore(sc, B_small), BatchCore(sc, B_small + 1)
    seeds = list(range(B_small))
    small.reset(seeds=seeds)
    large.reset(seeds=seeds + [99])
    assert small.geometry().veh_dist is not None and large.geometry().veh_dist is None
    np.testing.assert_array_equal(small.clearances()[1], large.clearances()[1][:-1])
    np.testing.assert_array_equal(small.clearances()[0], large.clearances()[0][:-1])


def test_one_row_tables_equal_the_batched_path():
    """B = 1 reads the reference and obstacles from tables of the episode; B = 2 computes them."""
    sc = fe.get_scenario("Formation-MovingObstacle-v0")
    one, two = BatchCore(sc, 1), BatchCore(sc, 2)
    one.reset(seeds=[0])
    two.reset(seeds=[0, 0])
    u = np.zeros((1, 10, 2))
    for _ in range(57):
        one.step(u)
        two.step(np.repeat(u, 2, axis=0))
    np.testing.assert_array_equal(one.state()[0], two.state()[0])
    np.testing.assert_array_equal(one.surfaces()[0], two.surfaces()[0])


# the row-by-row kernels (formation_env/compiled/costs.py), compiled and as the plain Python they are
KERNEL_RUNS = [pytest.param(False, id="python"),
               pytest.param(True, id="compiled", marks=pytest.mark.skipif(not jit.JIT, reason="numba off"))]


def _kernel(fn, compiled):
    return fn if compiled else getattr(fn, "py_func", fn)


@pytest.mark.parametrize("compiled", KERNEL_RUNS)
@pytest.mark.parametrize("formation", [fe.triangle(4, 1.0), fe.line(3, 1.0), fe.grid(3, 4, 1.0), fe.line(1, 1.0)],
                         ids=["triangle", "line", "grid", "single"])
def test_player_cost_kernel_equals_the_edge_by_edge_sum_and_the_array_code(compiled, formation):
    f = formation
    rows = fastpaths.EdgeRows(f.edges, f.running_weights, f.leader, 5.0, f.n_vehicles)
    err = np.random.default_rng(len(f.edges)).normal(size=(70, f.n_vehicles, 2 * f.dim))
    got = np.empty((70, f.n_vehicles)), np.empty((70, f.n_vehicles))
    _kernel(kernels.player_costs, compiled)(err, rows.heads, rows.tails, rows.leader, rows.lam, rows.incident, *got)
    for a, b, c in zip(got, rows.costs_plain(err), rows.costs_arrays(err), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(a, c, rtol=1e-13, atol=1e-13)
    one = np.empty((1, f.n_vehicles)), np.empty((1, f.n_vehicles))
    _kernel(kernels.player_costs, compiled)(err[5:6], rows.heads, rows.tails, rows.leader, rows.lam, rows.incident,
                                            *one)
    for a, b in zip(one, got, strict=True):
        np.testing.assert_array_equal(a[0], b[5])          # a row alone: the same bits


@pytest.mark.parametrize("compiled", KERNEL_RUNS)
@pytest.mark.parametrize("m", [1, 2, 3])
def test_nearest_vehicle_kernel_equals_the_array_code_bit_for_bit(compiled, m):
    p = np.random.default_rng(m).normal(size=(40, 9, m))
    p[3, 4] = p[3, 7]                                      # two vehicles on the same spot
    out = np.empty((40, 9))
    _kernel(kernels.nearest_vehicle_distance, compiled)(p, out)
    np.testing.assert_array_equal(out, fastpaths.nearest_vehicle_distance_arrays(p))
    np.testing.assert_allclose(out, fastpaths.nearest_vehicle_distance_plain(p), rtol=1e-13)
    assert out[3, 4] == 0.0


@pytest.mark.parametrize("compiled", KERNEL_RUNS)
@pytest.mark.parametrize(("m", "K"), [(1, 2), (2, 0), (2, 3), (3, 1)])
def test_relative_kernel_equals_the_array_code_and_the_gather_path(compiled, m, K):
    rng = np.random.default_rng(10 * m + K)
    B, N = 30, 7
    p, v, p_d, v_d = (rng.normal(size=(B, N, m)) for _ in range(4))
    obs_p = rng.normal(size=(B, K, m))
    p_d[2, 3] = p[2, 3]                                    # a vehicle on its slot: distance 0
    out = np.empty((B, N, 2 * m)), np.empty((B, N, K, m)), np.empty((B, N, K)), np.empty((B, N))
    _kernel(layout.relative_rows, compiled)(p, v, p_d, v_d, obs_p, *out)
    for a, b in zip(out, fastpaths.relative_arrays(p, v, p_d, v_d, obs_p), strict=True):
        np.testing.assert_array_equal(a, b)
    # the small-batch geometry (one gather of vehicles, obstacles and slots) has the same values
    g = fe.sim.geometry.geometry(p, v, p_d, v_d, obs_p, vehicle_distances=True)
    for a, b in zip(out, (g.err, g.obs_rel, g.obs_dist, g.slot_dist), strict=True):
        np.testing.assert_array_equal(a, b)
    assert out[3][2, 3] == 0.0
    np.testing.assert_allclose(out[2], np.linalg.norm(obs_p[:, None] - p[:, :, None], axis=-1), rtol=1e-15)


@pytest.mark.parametrize("compiled", KERNEL_RUNS)
@pytest.mark.parametrize(("n", "m", "k"), [(10, 2, 1), (3, 3, 2), (4, 2, 0), (1, 1, 3)])
def test_pack_kernel_equals_the_layouts_pack(compiled, n, m, k):
    rng = np.random.default_rng(n + m + k)
    B = 11
    lay = fe.StateLayout(n, m, k)
    parts = dict(p=rng.normal(size=(B, n, m)), v=rng.normal(size=(B, n, m)), p_d=rng.normal(size=(B, n, m)),
                 v_d=rng.normal(size=(B, n, m)), a_ref=rng.normal(size=(B, m)), obs_p=rng.normal(size=(B, k, m)),
                 obs_v=rng.normal(size=(B, k, m)), obs_r=rng.uniform(0.1, 1, (B, k)),
                 obs_present=rng.integers(0, 2, (B, k)).astype(bool), t=rng.uniform(size=B))
    out = np.full((B, lay.dim), np.nan)
    _kernel(layout.pack_rows, compiled)(*parts.values(), out)
    want = lay.pack(**parts)
    np.testing.assert_array_equal(out, want)
    np.testing.assert_array_equal(lay.unpack(out)["obs_present"], parts["obs_present"])


def test_the_core_takes_the_kernels_exactly_where_numba_compiles():
    k = fastpaths.compiled_kernels()
    assert (k is not None) == jit.JIT
    if k is not None:
        from formation_env.compiled import step

        assert (k.costs, k.layout, k.step) == (kernels, layout, step)


@pytest.mark.skipif(not jit.JIT, reason="numba off: the array code is all there is")
@pytest.mark.parametrize("B", [3, 200])
def test_vector_env_steps_are_the_same_bits_with_the_kernels_and_the_array_code(monkeypatch, B):
    """The whole step (states, rewards, every info) by the kernels and by the array code."""
    def run(kernels_on):
        monkeypatch.setattr(fastpaths, "_compiled", None if kernels_on else False)
        env = gym.make_vec("Formation-RandomObstacles-v0", num_envs=B, vectorization_mode="vector_entry_point",
                           reference_info=True)
        out = [env.reset(seed=4)]
        rng = np.random.default_rng(0)
        for _ in range(30):
            out.append(env.step(rng.uniform(-2, 2, (B, 10, 2))))
        env.close()
        return out

    for a, b in zip(run(True), run(False), strict=True):
        for x, y in zip(a, b, strict=True):
            if isinstance(x, dict):
                assert x.keys() == y.keys()
                for key in x:
                    np.testing.assert_array_equal(x[key], y[key], err_msg=key)
            else:
                np.testing.assert_array_equal(x, y)


# the core's fused step (formation_env/compiled/step.py) against its step by the separate kernels
def _three_d():
    return fe.Scenario(id="Formation-Test3D-v0", formation=fe.triangle(3, m=3),
                       reference=fe.StraightLine((0, 0, 0), (1, 0, 0)), init_noise=0.3,
                       obstacles=(fe.Obstacle((3, 0.2, 0.1), 0.6, velocity=(-0.5, 0, 0), appear_time=1.0),),
                       duration=6.0)


def _steps_by_both_routes(monkeypatch, scenario, B, steps, max_episode_steps=None):
    """Every step's outputs of a core with the fused step and of one without it (the separate kernels)."""
    from formation_env.sim import core as core_module

    def run(fused):
        monkeypatch.setattr(core_module, "advance", fastpaths.advance if fused else lambda *a, **k: None)
        c = BatchCore(scenario, B, max_episode_steps=max_episode_steps)
        c.reset(seeds=list(range(B)))
        rng, out = np.random.default_rng(1), []
        for _ in range(steps):
            u = rng.uniform(-scenario.u_max, scenario.u_max, (B, c.N, c.m))
            costs = c.running_costs(u)                       # of the state the action is taken in
            c.step(u)
            took = "state" in c._memo
            obs, veh = c.clearances()
            out.append(dict(took=took, p=c.p, v=c.v, obs=obs, veh=veh, slot=c.slot_errors(), state=c.state(),
                            **costs))
        g = c.geometry()                                   # computed from the state after a fused step too
        out.append(dict(err=g.err, rel=g.obs_rel, dist=g.obs_dist, surfaces=c.surfaces(), again=c.state(),
                        clear=np.stack(c.clearances())))
        return out

    return run(True), run(False)


def _assert_same_bits(fused, separate):
    """Every step's outputs of the two routes equal, bit for bit (all but "took", the route the step took)."""
    for a, b in zip(fused, separate, strict=True):
        assert a.keys() == b.keys()
        for key in a.keys() - {"took"}:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


@pytest.mark.skipif(not jit.JIT, reason="numba off: the array code is all there is")
@pytest.mark.parametrize(("sid", "B"), [("Formation-MovingObstacle-v0", 60), ("Formation-Free-v0", 60),
                                        ("Formation-AppearingBigObstacle-v0", 600),
                                        ("Formation-RandomObstacles-v0", 80), ("3d", 200)])
def test_the_fused_step_gives_the_separate_kernels_bits(monkeypatch, sid, B):
    sc = _three_d() if sid == "3d" else fe.get_scenario(sid, init_noise=0.3)
    if sid == "Formation-RandomObstacles-v0":                # six drawn per row, moving ones among them
        sc = dataclasses.replace(sc, random_obstacles=fe.RandomObstacles(count=6, gap=1.0))
    fused, separate = _steps_by_both_routes(monkeypatch, sc, B, 200 if sid != "3d" else 55)
    assert B * sc.formation.n_vehicles > fastpaths.PAIRWISE_MAX_VEHICLES      # where the core takes it
    assert all(s["took"] for s in fused[:-1]) and not any(s["took"] for s in separate[:-1])
    _assert_same_bits(fused, separate)
    if sc.n_obstacle_slots:                                  # obstacles there, and appearing on the way
        there = [np.isfinite(s["obs"]).all(axis=1) for s in fused[:-1]]
        assert there[-1].all()
        assert not there[0].any() if sid in ("3d", "Formation-AppearingBigObstacle-v0") else there[0].all()


@pytest.mark.skipif(not jit.JIT, reason="numba off: the array code is all there is")
def test_the_fused_step_hands_each_result_out_once_and_steps_past_the_tables_without_it(monkeypatch):
    sc = fe.get_scenario("Formation-MovingObstacle-v0")
    c = BatchCore(sc, 60, max_episode_steps=3)
    c.reset(seeds=list(range(60)))
    u = np.zeros((60, 10, 2))
    c.step(u)
    first = c.state()
    first[:] = np.nan                                        # the caller's to change
    assert np.isfinite(c.state()).all()
    a, b = c.clearances(), c.clearances()
    assert a[0] is not b[0]
    np.testing.assert_array_equal(a[0], b[0])
    # the tables hold steps 0 .. max_episode_steps; past them the array route steps on, the same values
    fused, separate = _steps_by_both_routes(monkeypatch, sc, 60, 6, max_episode_steps=3)
    assert [s["took"] for s in fused[:-1]] == [True, True, True, False, False, False]
    _assert_same_bits(fused, separate)


@pytest.mark.parametrize("compiled", KERNEL_RUNS)
def test_the_fused_kernel_runs_as_plain_python_too(compiled):
    """The kernel as written (numba off) and compiled fill the same bits as the core's array route."""
    from formation_env.compiled import step as step_kernels

    sc = fe.get_scenario("Formation-AppearingBigObstacle-v0", init_noise=0.3)
    B = 7
    c = BatchCore(sc, B)
    c.reset(seeds=list(range(B)))
    for _ in range(150):                                     # the obstacle is there, near the team
        c.step(np.zeros((B, c.N, c.m)))
    u = np.random.default_rng(3).uniform(-1, 1, (B, c.N, c.m))
    out = fastpaths.Advanced(np.empty((B, c.N, c.m)), np.empty((B, c.N, c.m)), *(np.empty((B, c.N)) for _ in range(5)),
                             np.empty((B, c.layout.dim)))
    E = c._edges
    _kernel(step_kernels.advance_rows, compiled)(
        c.p, c.v, u, c.steps + 1, sc.dt, *c._desired_table(), c.obs_center, c.obs_velocity, c.obs_appear,
        c.obs_radius, sc.vehicle_radius, E.heads, E.tails, E.leader, E.lam, E.incident, *out)
    c.step(u)                                                # B N <= PAIRWISE_MAX_VEHICLES: the array route
    assert "state" not in c._memo
    formation, tracking = E.costs_arrays(c.geometry().err)
    want = (c.p, c.v, c.slot_errors(), *c.clearances(), formation, tracking, c.state())
    for name, a, b in zip(fastpaths.Advanced._fields, out, want, strict=True):
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert np.isfinite(out.obstacle_clearance).all() and out.obstacle_clearance.min() < 2.0

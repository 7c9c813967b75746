"""Each fast path of the core against its plain version, on both sides of every switch."""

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
        assert (k.costs, k.layout) == (kernels, layout)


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

"""Dynamics, formations, references, obstacles and the state layout."""

import dataclasses
import math
import warnings

import numpy as np
import pytest
import scipy.linalg

from formation_env import (
    Circle,
    DisconnectedGraphError,
    Formation,
    Obstacle,
    StateLayout,
    StraightLine,
    Waypoints,
    grid,
    line,
    triangle,
    wedge,
)
from formation_env.sim.dynamics import step, zoh_matrices


# ------------------------------------------------------------------------- dynamics
def test_zoh_step_matches_matrix_exponential():
    rng = np.random.default_rng(1)
    p, v, a = rng.normal(size=(3, 4, 5, 3))
    dt = 0.37
    # continuous double integrator with constant input, per axis: [p, v, a] augmented
    Ac = np.array([[0, 1, 0], [0, 0, 1], [0, 0, 0]], float)
    E = scipy.linalg.expm(Ac * dt)
    p1, v1 = step(p, v, a, dt)
    np.testing.assert_allclose(p1, E[0, 0] * p + E[0, 1] * v + E[0, 2] * a, atol=1e-12)
    np.testing.assert_allclose(v1, E[1, 1] * v + E[1, 2] * a, atol=1e-12)
    Phi, Gam = zoh_matrices(dt)
    np.testing.assert_allclose(Phi @ np.array([p[0, 0, 0], v[0, 0, 0]]) + Gam[:, 0] * a[0, 0, 0],
                               [p1[0, 0, 0], v1[0, 0, 0]])


def test_step_is_batched_and_pure():
    p = np.zeros((2, 3, 2))
    v = np.ones((2, 3, 2))
    a = np.zeros((2, 3, 2))
    p1, v1 = step(p, v, a, 0.1)
    assert p1.shape == (2, 3, 2) and np.allclose(p1, 0.1) and np.all(p == 0)


# ------------------------------------------------------------------------ formations
def test_thesis_triangle():
    f = triangle(4)
    assert f.n_vehicles == 10 and len(f.edges) == 18 and f.leader == 0 and f.dim == 2
    lengths = [np.linalg.norm(f.offsets[a] - f.offsets[b]) for a, b in f.edges]
    np.testing.assert_allclose(lengths, 1.0)
    assert triangle(6).n_vehicles == 21 and triangle(4, m=3).dim == 3


@pytest.mark.parametrize("f,n,q", [(line(5), 5, 4), (line(3, abreast=False), 3, 2), (wedge(3), 7, 9),
                                   (grid(3, 4), 12, 17), (triangle(1), 1, 0)])
def test_constructors(f, n, q):
    assert f.n_vehicles == n and len(f.edges) == q
    assert np.all(f.offsets[f.leader] == 0)
    # the Laplacian of a connected graph has rank N - 1 (thesis Lemma 5.1)
    assert np.linalg.matrix_rank(f.laplacian()) == n - 1


def test_shape_error_ignores_translation():
    f = triangle(3)
    assert np.allclose(f.shape_error(f.offsets + [3.0, -2.0]), 0.0)
    moved = f.offsets.copy()
    moved[5] += [0.3, 0.4]
    assert f.shape_error(moved).max() == pytest.approx(0.5)


def test_formation_is_frozen_and_hashable():
    f = triangle(2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        f.leader = 1
    with pytest.raises(ValueError):
        f.offsets[0, 0] = 1.0
    assert f == triangle(2) and hash(f) == hash(triangle(2)) and f != triangle(3)


@pytest.mark.parametrize("kwargs,err,match", [
    (dict(offsets=[[0, 0], [1, 0], [2, 0]], edges=[(0, 1)]), DisconnectedGraphError, r"vehicles \[2\]"),
    (dict(offsets=[[0, 0], [1, 0]], edges=[(0, 1)], running_weights=[0.0]), ValueError, "running_weights"),
    (dict(offsets=[[0, 0], [1, 0]], edges=[(0, 1)], terminal_weights=[-1.0]), ValueError, "terminal_weights"),
    (dict(offsets=[[0, 0], [1, 0]], edges=[(0, 1)], running_weights=[1, 1]), ValueError, "one entry per edge"),
    (dict(offsets=[[0, 0], [1, 0]], edges=[(0, 0)]), ValueError, "self-loop"),
    (dict(offsets=[[0, 0], [1, 0]], edges=[(0, 1), (1, 0)]), ValueError, "twice"),
    (dict(offsets=[[0, 0], [1, 0]], edges=[(0, 2)]), ValueError, "outside"),
    (dict(offsets=[[1, 0], [0, 0]], edges=[(0, 1)]), ValueError, "leader's offset"),
    (dict(offsets=[[0, 0], [np.nan, 0]], edges=[(0, 1)]), ValueError, "finite"),
    (dict(offsets=[[0, 0, 0, 0]], edges=[]), ValueError, "1, 2 or 3 columns"),
    (dict(offsets=[[0, 0], [1, 0]], edges=[(0, 1)], leader=5), ValueError, "leader"),
])
def test_bad_formations(kwargs, err, match):
    with pytest.raises(err, match=match):
        Formation(**kwargs)


@pytest.mark.parametrize("call,match", [(lambda: triangle(0), "rows"), (lambda: line(3, spacing=0), "spacing"),
                                        (lambda: wedge(2, angle_deg=95), "angle_deg"),
                                        (lambda: grid(2, -1), "cols")])
def test_bad_constructor_arguments(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# ------------------------------------------------------------------------ references
def _check_derivatives(ref, ts):
    h = 1e-5
    p, v, a = ref(ts)
    pp, vp, _ = ref(ts + h)
    pm, vm, _ = ref(ts - h)
    np.testing.assert_allclose((pp - pm) / (2 * h), v, atol=1e-6)
    np.testing.assert_allclose((vp - vm) / (2 * h), a, atol=1e-5)


def test_references_are_consistent():
    ts = np.linspace(0.3, 19.7, 25)
    _check_derivatives(StraightLine((0, 0), (1.0, 0.5)), ts)
    c = Circle((1.0, 2.0), 5.0, 1.5, phase=0.3)
    _check_derivatives(c, ts)
    np.testing.assert_allclose(np.linalg.norm(c(ts)[0] - [1, 2], axis=-1), 5.0)
    np.testing.assert_allclose(np.linalg.norm(c(ts)[1], axis=-1), 1.5)
    w = Waypoints([(0, 0), (5, 0), (8, 4), (12, 4)], 1.0)
    _check_derivatives(w, np.linspace(0.2, 11.5, 17))
    knots = np.concatenate([[0], np.cumsum([5, 5, 4])])
    np.testing.assert_allclose(w(knots)[0], w.points, atol=1e-12)
    # after the last knot: a straight line at the final velocity
    p_end, v_end, a_end = w(30.0)
    np.testing.assert_allclose(v_end, [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(a_end, 0.0)
    assert Circle((0, 0, 1), 2.0, 1.0).dim == 3


def test_bad_references():
    with pytest.raises(ValueError, match="shape"):
        StraightLine((0, 0), (1, 0, 0))
    with pytest.raises(ValueError, match="radius"):
        Circle((0, 0), -1.0, 1.0)
    with pytest.raises(ValueError, match="consecutive"):
        Waypoints([(0, 0), (0, 0)], 1.0)
    with pytest.raises(ValueError, match="speed"):
        Circle((0, 0), 1.0, 0.0)


# ------------------------------------------------------------------------ obstacles
def test_obstacles():
    assert Obstacle((1, 2), 0.5).kind == "static"
    assert Obstacle((1, 2), 0.5, (1, 0)).kind == "moving"
    assert Obstacle((1, 2), 0.5, appear_time=3).kind == "appearing"
    for bad, match in [(dict(radius=0.0), "radius"), (dict(radius=-1.0), "radius"),
                       (dict(radius=1.0, appear_time=-1), "appear_time"),
                       (dict(radius=1.0, velocity=(1, 2, 3)), "velocity")]:
        with pytest.raises(ValueError, match=match):
            Obstacle((0, 0), **bad)


# ------------------------------------------------------------------------ state layout
def test_state_layout_round_trip():
    lay = StateLayout(n=3, m=2, k=2)
    rng = np.random.default_rng(0)
    B = 4
    parts = dict(p=rng.normal(size=(B, 3, 2)), v=rng.normal(size=(B, 3, 2)), p_d=rng.normal(size=(B, 3, 2)),
                 v_d=rng.normal(size=(B, 3, 2)), a_ref=rng.normal(size=(B, 2)),
                 obs_p=rng.normal(size=(B, 2, 2)), obs_v=rng.normal(size=(B, 2, 2)),
                 obs_r=rng.uniform(0.1, 1, size=(B, 2)), obs_present=rng.integers(0, 2, (B, 2)).astype(bool),
                 t=rng.uniform(size=B))
    s = lay.pack(**parts)
    assert s.shape == (B, lay.dim) == (B, 4 * 3 * 2 + 2 + 2 * 6 + 1)
    assert len(lay.names()) == lay.dim
    out = lay.unpack(lay.validate(s)[0])
    for k, val in parts.items():
        np.testing.assert_array_equal(out[k], val)
    np.testing.assert_array_equal(lay.obstacle_radii(s), parts["obs_r"])
    assert lay.obstacle_radii(s).base is not None                       # a view, no copy
    # z is [p_0, v_0, p_1, v_1, ...]
    np.testing.assert_array_equal(s[0, :4], np.concatenate([parts["p"][0, 0], parts["v"][0, 0]]))
    assert lay.names()[:4] == ["z.p_0.x", "z.p_0.y", "z.v_0.x", "z.v_0.y"]


def test_state_validation_names_the_bad_entry():
    lay = StateLayout(2, 2, 1)
    s = np.zeros(lay.dim)
    s[lay.names().index("obstacle_0.radius")] = 1.0
    s[5] = math.nan
    with pytest.raises(ValueError, match=r"nan at entry 5 \(z.p_1.y\)"):
        lay.validate(s)
    with pytest.raises(ValueError, match="shape"):
        lay.validate(np.zeros(lay.dim + 1))
    for bad in (math.inf, -math.inf):
        s[5] = bad
        with pytest.raises(ValueError, match=f"{bad} at entry 5"):
            lay.validate(s)
    s[5], s[6] = 1e308, 1e308        # finite entries whose sum overflows: accepted, silently
    for rows in (1, 64):             # one row is checked entry by entry, a big batch by its sum first
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert lay.validate(np.tile(s, (rows, 1)))[0][0, 5] == 1e308
    big = np.tile(s, (100, 1))
    big[70, 6] = -math.inf
    with pytest.raises(ValueError, match=r"-inf at entry 6 \(z.v_1.x\) of batch row 70"):
        lay.validate(big)
    s[5] = s[6] = 0
    s[lay.names().index("obstacle_0.radius")] = 0.0
    with pytest.raises(ValueError, match="radius"):
        lay.validate(s)

"""The acceleration-level NSB obstacle task, on single vehicles with known answers."""

import math

import numpy as np
import pytest

from formation_env import NSBParams
from formation_env.control.nsb import nsb_command
from formation_env.sim.dynamics import step

P = NSBParams(activation="switched")      # this file: the switched layer; test_nsb_smooth.py: the default


def one(p, v, u, obs, d, obs_v=(0.0, 0.0), active=False, side=0.0, params=P, present=True):
    a, act, sd = nsb_command(np.array([[p]], float), np.array([[v]], float), np.array([[u]], float),
                             np.array([[obs]], float), np.array([[obs_v]], float),
                             np.array([[present]]), np.array([[d]], float),
                             np.array([[[active]]]), np.array([[[side]]], float), params)
    return a[0, 0], bool(act[0, 0, 0]), float(sd[0, 0, 0])


def test_far_or_absent_obstacle_leaves_the_command_alone():
    u = (0.3, -0.2)
    assert one((0, 0), (1, 0), u, (10, 0), 2.0) == (pytest.approx(u), False, 0.0)
    a, act, _ = one((0, 0), (1, 0), (1, 0), (1, 0), 2.0, present=False)
    assert not act and np.allclose(a, (1, 0))


def test_radial_part_is_the_task_and_tangential_part_the_projected_nominal():
    p, v, obs, d = np.array([0.0, -1.5]), np.array([0.5, 0.8]), np.array([0.0, 0.0]), 2.0
    u = np.array([1.0, 1.0])                  # points inward (conflict) with tangential part
    a, act, _ = one(p, v, u, obs, d)
    assert act
    r = (p - obs) / np.linalg.norm(p - obs)
    sig, sig_d = np.linalg.norm(p - obs), r @ v
    cent = (v @ v - sig_d ** 2) / sig
    assert r @ a == pytest.approx(P.k_p * (d - sig) - P.k_d * sig_d - cent)
    N = np.eye(2) - np.outer(r, r)
    np.testing.assert_allclose(N @ a, N @ u)   # inward push 1 < tangential 1 / min_slide: no boost


def test_no_conflict_no_task():
    # inside the circle but the nominal already pushes outward harder than the task
    a, act, _ = one((0, -1.5), (0, 0), (0, -20.0), (0, 0), 2.0)
    assert not act and np.allclose(a, (0, -20))


def _run(p0, v0, goal, obs, d, T=30.0, dt=0.05, params=P, obs_v=(0.0, 0.0)):
    """A point vehicle with a PD nominal toward ``goal`` (none: coasting), NSB against one obstacle."""
    p, v = np.array([[p0]], float), np.array([[v0]], float)
    act, side = np.zeros((1, 1, 1), bool), np.zeros((1, 1, 1))
    obs0, ov = np.array(obs, float), np.array(obs_v, float)
    sig, flags = [], []
    for k in range(int(T / dt)):
        o = obs0 + ov * k * dt
        u = np.zeros_like(p) if goal is None else 1.0 * (np.array(goal) - p) - 2.0 * v
        a, act, side = nsb_command(p, v, u, o[None, None], ov[None, None], np.ones((1, 1), bool),
                                   np.full((1, 1), d), act, side, params)
        sig.append(np.linalg.norm(p[0, 0] - o))
        flags.append(bool(act[0, 0, 0]))
        p, v = step(p, v, a, dt)
    return p[0, 0], np.array(sig), np.array(flags)


def test_head_on_deadlock_is_escaped():
    # goal straight behind the obstacle: the projection alone cancels the command
    end, sig, flags = _run((0, 0), (0, 0), (10, 0), (5, 0), 1.5)
    assert np.linalg.norm(end - (10, 0)) < 0.1           # got round and reached the goal
    assert sig.min() > 1.5 - 0.05                        # never sank into the safety circle
    toggles = np.count_nonzero(np.diff(flags.astype(int)))
    assert toggles <= 4                                  # no chattering at the boundary
    stuck, _, _ = _run((0, 0), (0, 0), (10, 0), (5, 0), 1.5, params=NSBParams(activation="switched", min_slide=0.0))
    assert np.linalg.norm(stuck - (10, 0)) > 5           # without the escape it stalls


def test_lookahead_stops_a_fast_vehicle_on_the_circle():
    d, speed = 1.0, 3.0
    # coasting head-on: a purely radial, one-dimensional problem with a closed form
    fast = dict(p0=(-6, 0.0), v0=(speed, 0), goal=None, obs=(0, 0.0), d=d, T=4.0, dt=0.001)
    _, sig, _ = _run(**fast)
    assert sig.min() > d - 0.02
    # activated at the circle itself it sinks by |sigma_dot| / (e omega) (critically damped)
    _, sig0, _ = _run(**fast, params=NSBParams(activation="switched", lookahead=0.0))
    omega = math.sqrt(P.k_p)
    assert d - sig0.min() == pytest.approx(speed / (math.e * omega), rel=0.01)


def test_moving_obstacle_keeps_its_distance():
    # an obstacle driving into a vehicle that wants to stay put
    _, sig, _ = _run((0, 0.2), (0, 0), (0, 0.2), (8, 0), 1.5, T=12.0, obs_v=(-1.5, 0.0))
    assert sig.min() > 1.5 - 0.05


def test_two_active_obstacles_primary_holds_and_secondary_is_met():
    p, v, u = np.array([[[0.0, 0.0]]]), np.array([[[1.0, 0.0]]]), np.array([[[2.0, 0.0]]])
    obs = np.array([[[1.0, 0.8], [1.0, -0.8]]])
    a, act, _ = nsb_command(p, v, u, obs, np.zeros_like(obs), np.ones((1, 2), bool), np.full((1, 2), 1.5),
                            np.zeros((1, 1, 2), bool), np.zeros((1, 1, 2)), P)
    assert act.all()
    radial = []
    for k in range(2):
        q = p[0, 0] - obs[0, k]
        r = q / np.linalg.norm(q)
        sig, sig_d = np.linalg.norm(q), r @ v[0, 0]
        cent = (v[0, 0] @ v[0, 0] - sig_d ** 2) / sig
        radial.append((r @ a[0, 0], P.k_p * (1.5 - sig) - P.k_d * sig_d - cent))
    # symmetric: obstacle 0 is primary (argmin), held with equality; obstacle 1 at least met
    assert radial[0][0] == pytest.approx(radial[0][1])
    assert radial[1][0] >= radial[1][1] - 1e-9


def test_wedge_between_two_obstacles_is_not_a_trap():
    # two obstacles whose safety circles overlap, the goal straight behind the gap
    p, v = np.array([[[0.0, 0.0]]]), np.zeros((1, 1, 2))
    obs = np.array([[[5.0, 0.7], [5.0, -0.7]]])
    act, side = np.zeros((1, 1, 2), bool), np.zeros((1, 1, 2))
    dt, least = 0.05, np.inf
    for _ in range(int(40 / dt)):
        u = 1.0 * (np.array([10.0, 0.0]) - p) - 2.0 * v
        a, act, side = nsb_command(p, v, u, obs, np.zeros_like(obs), np.ones((1, 2), bool), np.full((1, 2), 1.2),
                                   act, side, P)
        p, v = step(p, v, a, dt)
        least = min(least, np.linalg.norm(p[0, 0] - obs[0], axis=1).min())
    assert np.linalg.norm(p[0, 0] - (10, 0)) < 0.1    # went round the pair and reached the goal
    assert least > 1.2 - 0.05


@pytest.mark.parametrize("kw", [dict(k_p=0), dict(k_d=-1), dict(hysteresis=-0.1), dict(lookahead=math.inf)])
def test_bad_params(kw):
    with pytest.raises(ValueError):
        NSBParams(**kw)

"""The PettingZoo, Gymnasium and vector environments, over the whole registry."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test
from pettingzoo.utils.conversions import parallel_to_aec

import formation_env as fe

IDS = fe.scenarios.BUILTIN_SCENARIOS


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value.*")
        yield


@pytest.mark.parametrize("sid", IDS)
def test_pettingzoo_api_seed_and_render(sid):
    parallel_api_test(fe.parallel_env(sid), num_cycles=60)
    parallel_seed_test(lambda: fe.parallel_env(sid), num_cycles=40)
    render_test(lambda render_mode=None: parallel_to_aec(fe.parallel_env(sid, render_mode=render_mode)))


@pytest.mark.parametrize("sid", IDS)
def test_gymnasium_check_env(sid):
    env = gym.make(sid)
    assert env.spec.max_episode_steps == fe.get_scenario(sid).n_steps
    check_env(env.unwrapped)
    check_env(gym.make(sid, action_mode="residual", render_mode="rgb_array").unwrapped)


def test_sb3_check_env():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker", reason="needs the train extra")
    sb3.check_env(gym.make("Formation-MovingObstacle-v0").unwrapped, warn=False)


def test_make_with_module_prefix():
    assert gym.make("formation_env:Formation-Free-v0").unwrapped.scenario.id == "Formation-Free-v0"


def _run_single(sid, seed, actions, **kw):
    env = gym.make(sid, **kw)           # with Gymnasium's TimeLimit when max_episode_steps is given
    obs, _ = env.reset(seed=seed)
    out, again = [obs], False
    for a in actions:
        if again:                       # what next-step autoreset does in the vector env
            obs, _ = env.reset()
            out.append((obs, 0.0, False, False))
            again = False
            continue
        obs, r, te, tr, _ = env.step(a)
        out.append((obs, r, te, tr))
        again = te or tr
    return out


@pytest.mark.parametrize("sid,kw", [("Formation-RandomObstacles-v0", {}),
                                    ("Formation-StaticObstacle-v0", {"terminate_on_collision": True}),
                                    ("Formation-TwoObstaclesInLine-v0", {"action_mode": "residual"})])
def test_vector_env_equals_single_envs_bit_for_bit(sid, kw):
    B, T = 3, 130
    envs = gym.make_vec(sid, num_envs=B, vectorization_mode="vector_entry_point", max_episode_steps=60, **kw)
    assert isinstance(envs.unwrapped, fe.FormationVectorEnv)
    acts = np.random.default_rng(0).uniform(-3, 3, size=(T, B, 10, 2)).astype(np.float32)
    obs0, _ = envs.reset(seed=11)
    vec = [envs.step(acts[k]) for k in range(T)]
    for i in range(B):
        single = _run_single(sid, 11 + i, acts[:, i], max_episode_steps=60, **kw)
        np.testing.assert_array_equal(single[0], obs0[i])
        for k in range(T):
            o, r, te, tr = single[k + 1]
            np.testing.assert_array_equal(vec[k][0][i], o)
            assert (vec[k][1][i], vec[k][2][i], vec[k][3][i]) == (r, te, tr)
    ends = np.array([v[2] | v[3] for v in vec])
    assert ends.any()                   # the run did cross episode ends


def test_reference_driving_pettingzoo_reproduces_simulate():
    sid = "Formation-OncomingSmallObstacle-v0"
    sc = fe.get_scenario(sid)
    res = fe.simulate(sc, fe.NashNSBBCPolicy(sc), seed=4, compiled=False)  # the array loop: one pipeline
    env = fe.parallel_env(sid)
    env.reset(seed=4)
    policy = fe.NashNSBBCPolicy(sc)
    names = env.possible_agents
    p = [env.state()[:40].reshape(10, 2, 2)[:, 0]]
    while env.agents:
        u = policy(env.state())
        _, _, _, _, infos = env.step({a: u[int(a.split("_")[1])] for a in names})
        p.append(env.state()[:40].reshape(10, 2, 2)[:, 0])
    np.testing.assert_array_equal(np.array(p), res.p)
    # the reference action in the infos (asked for) is that same controller's
    sc2 = fe.parallel_env(sid, reference_info=True)
    _, infos = sc2.reset(seed=4)
    np.testing.assert_array_equal(infos["vehicle_3"]["reference_action"], fe.NashNSBBCPolicy(sc)(sc2.state())[3])


@pytest.mark.parametrize("reference_info", [True, False, None])
def test_pettingzoo_infos_are_the_episode_arrays(reference_info):
    env = fe.parallel_env("Formation-AppearingSmallObstacle-v0", reference_info=reference_info)
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(30):
        _, _, _, _, infos = env.step({a: rng.uniform(-10, 10, 2) for a in env.agents})
        arrays = env._ep.infos
        assert ("reference_action" in arrays) == bool(reference_info)     # None: off, no reference named
        for a in env.possible_agents:
            i = int(a.split("_")[1])
            assert list(infos[a]) == list(arrays)                       # every key, in the same order
            for k, arr in arrays.items():
                assert type(infos[a][k]) is type(arr[0, i].tolist())    # plain Python values
                np.testing.assert_array_equal(infos[a][k], arr[0, i])


def test_gym_residual_zero_is_the_reference():
    sid = "Formation-MovingObstacle-v0"
    sc = fe.get_scenario(sid)
    res = fe.simulate(sc, fe.NashNSBBCPolicy(sc), seed=2, compiled=False)  # the array loop: one pipeline
    env = gym.make(sid, action_mode="residual")
    obs, _ = env.reset(seed=2)
    done = False
    while not done:
        obs, r, te, tr, info = env.step(np.zeros((10, 2), np.float32))
        done = te or tr
    np.testing.assert_array_equal(obs[:40].reshape(10, 2, 2)[:, 0], res.p[-1])


def test_reward_is_the_negated_running_cost_plus_penalty():
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    env = fe.parallel_env(sc.id, collision_penalty=2.5)
    env.reset(seed=0)
    lay, N = fe.StateLayout(10, 2, 1), 10
    game = fe.FormationGame(sc.formation, 10.0)               # G_i does not depend on the horizon
    _, _, _, G, _ = game.full_matrices()
    saw_contact = False
    for _ in range(200):
        s = lay.unpack(env.state()[None])
        e = s["e"][0].reshape(-1)                       # z - z_d, [p_0, v_0, p_1, ...]
        u = np.tile([0.05, 0.0], (N, 1))                 # drives the team into the obstacle
        _, rew, _, _, infos = env.step({a: u[0] for a in env.agents})
        for a in env.possible_agents:
            i = int(a.split("_")[1])
            cost = e @ G[i] @ e + u[i] @ u[i]
            contact = infos[a]["obstacle_contact"] or infos[a]["vehicle_contact"]
            saw_contact |= contact
            assert rew[a] == pytest.approx(-sc.dt * cost - 2.5 * contact, rel=1e-10, abs=1e-12)
    assert saw_contact


def test_terminate_on_collision():
    env = fe.parallel_env("Formation-StaticObstacle-v0", terminate_on_collision=True)
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, term, trunc, _ = env.step({a: np.zeros(2) for a in env.agents})
        steps += 1
    assert all(term.values()) and not any(trunc.values()) and steps < 400
    env = fe.parallel_env("Formation-StaticObstacle-v0")
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, term, trunc, _ = env.step({a: np.zeros(2) for a in env.agents})
        steps += 1
    assert steps == 400 and all(trunc.values()) and not any(term.values())


def test_local_observation_entries():
    env = fe.parallel_env("Formation-StaticObstacle-v0", k_obstacles=2, sensing_range=3.0)
    obs, _ = env.reset(seed=0)
    names = env.observation_names
    assert env.state_names[-1] == "t" and len(env.state_names) == env.state_space.shape[0]
    assert len(names) == env.observation_space("vehicle_0").shape[0]
    col = {n: i for i, n in enumerate(names)}
    o0, o4 = obs["vehicle_0"], obs["vehicle_4"]
    # on its slot, at the reference speed, far from the obstacle (15 m ahead, r = 1.5, sensing 3 m)
    assert o0[col["slot_error.x"]] == 0 and o0[col["velocity.x"]] == 1 and o0[col["is_leader"]] == 1
    assert o4[col["is_leader"]] == 0 and o4[col["tracking.position.x"]] == 0
    assert o0[col["obstacle_0.mask"]] == 0
    # vehicle 4 (row 2, middle) has 6 neighbours; the leader 2
    deg = lambda o: sum(o[col[f"neighbour_{j}.mask"]] for j in range(6))  # noqa: E731
    assert deg(o4) == 6 and deg(o0) == 2
    assert all(o4[col[f"neighbour_{j}.rel_error.x"]] == 0 for j in range(6))
    # drive straight on: the obstacle comes into range, nearest first, relative position right
    for _ in range(110):
        obs, *_ = env.step({a: np.zeros(2) for a in env.agents})
    o0 = obs["vehicle_0"]
    p0 = env.state()[:2]
    assert o0[col["obstacle_0.mask"]] == 1 and o0[col["obstacle_1.mask"]] == 0
    np.testing.assert_allclose(o0[[col["obstacle_0.rel_position.x"], col["obstacle_0.rel_position.y"]]],
                               np.array([15.0, -0.3]) - p0, rtol=1e-6)
    assert o0[col["obstacle_0.radius"]] == pytest.approx(1.5)


def test_bad_input():
    env = fe.parallel_env("Formation-MovingObstacle-v0")
    env.reset(seed=0)
    good = {a: np.zeros(2) for a in env.agents}
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step(dict(good, vehicle_3=np.zeros(3)))
    with pytest.raises(ValueError, match="nan"):
        env.step(dict(good, vehicle_3=np.array([np.nan, 0.0])))
    with pytest.raises(ValueError, match="outside the bound"):
        env.step(dict(good, vehicle_3=np.array([50.0, 0.0])))
    with pytest.raises(ValueError, match="missing"):
        env.step({"vehicle_0": np.zeros(2)})
    with pytest.raises(TypeError, match="unknown environment option 'terminate_on_colision'"):
        fe.parallel_env("Formation-MovingObstacle-v0", terminate_on_colision=True)
    with pytest.raises(TypeError, match="unknown environment option"):
        gym.make("Formation-MovingObstacle-v0", sensing=3.0)
    with pytest.raises(ValueError, match="action_mode"):
        gym.make("Formation-MovingObstacle-v0", action_mode="delta")
    with pytest.raises(ValueError, match="render_mode"):
        fe.parallel_env("Formation-MovingObstacle-v0", render_mode="ascii")
    genv = gym.make("Formation-MovingObstacle-v0").unwrapped
    genv.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(10, 2\) \(vehicles, axes\), got \(10, 3\)"):
        genv.step(np.zeros((10, 3)))
    venv = gym.make_vec("Formation-MovingObstacle-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.full((2, 10, 2), np.inf))
    with pytest.raises(fe.UnknownScenarioError, match="Did you mean"):
        fe.parallel_env("Formation-MovingObstacles-v0")


def test_rgb_array_frames():
    env = gym.make("Formation-MovingObstacle-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    assert gym.make("Formation-MovingObstacle-v0").unwrapped._renderer._renderer is None  # nothing drawn


def test_env_pages_are_up_to_date():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "docs" / "make_env_pages.py"
    run = subprocess.run([sys.executable, str(script), "--check"], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr


def test_formation_env_never_imports_torch_or_sb3():
    import subprocess
    import sys

    code = ("import formation_env, gymnasium as gym, sys; gym.make('Formation-Free-v0'); "
            "formation_env.parallel_env('Formation-Free-v0'); "
            "bad = [m for m in ('torch', 'stable_baselines3', 'supersuit') if m in sys.modules]; "
            "sys.exit(repr(bad) if bad else 0)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr


def _observation_by_hand(lay, f, p, v, p_d, v_d, obs_p, obs_v, obs_r, present):
    """The documented observation of every vehicle, one entry at a time (one row, B = 1)."""
    N, m = p.shape
    out = []
    for i in range(N):
        o = list(p[i] - p_d[i]) + list(v[i]) + list(v[i] - v_d[i])
        nbrs = f.neighbours(i)
        for j in range(lay.D):
            if j < len(nbrs):
                n = nbrs[j]
                o += list((p[n] - p[i]) - (f.offsets[n] - f.offsets[i])) + list(v[n] - v[i]) + [1.0]
            else:
                o += [0.0] * (2 * m + 1)
        seen = [(np.linalg.norm(obs_p[k] - p[i]) - obs_r[k], k) for k in range(len(obs_r))
                if present[k] and np.linalg.norm(obs_p[k] - p[i]) - obs_r[k] <= lay.sensing_range]
        seen.sort()
        for j in range(lay.k):
            if j < len(seen):
                k = seen[j][1]
                o += list(obs_p[k] - p[i]) + list(obs_v[k] - v[i]) + [obs_r[k], 1.0]
            else:
                o += [0.0] * (2 * m + 2)
        o += list(p[i] - p_d[i]) + list(v[i] - v_d[i]) if i == f.leader else [0.0] * (2 * m)
        out.append(o + [1.0 if i == f.leader else 0.0])
    return np.array(out)


@pytest.mark.parametrize("K", [1, 4])      # one obstacle (no sorting) and several (nearest first)
@pytest.mark.parametrize("k", [1, 2, 5])
def test_observations_match_a_hand_computation(k, K):
    f = fe.triangle(3)
    lay = fe.ObservationLayout(f, k_obstacles=k, sensing_range=2.5)
    rng = np.random.default_rng(k)
    B, N = 4, f.n_vehicles
    p = f.offsets + rng.normal(scale=0.3, size=(B, N, 2))
    # slots of one reference per row, as the core's: p_d = ref + offsets, one v_d for every vehicle
    v, p_d = rng.normal(size=(B, N, 2)), f.offsets + rng.normal(size=(B, 1, 2))
    v_d = np.broadcast_to(rng.normal(size=(B, 1, 2)), (B, N, 2))
    obs_p, obs_v = rng.uniform(-3, 3, size=(B, K, 2)), rng.normal(size=(B, K, 2))
    obs_r, present = rng.uniform(0.2, 1.0, size=(B, K)), rng.random((B, K)) < 0.8
    got = lay.build(p, v, p_d, v_d, obs_p, obs_v, obs_r, present)
    assert got.dtype == np.float32 and got.shape == (B, N, lay.dim)
    for b in range(B):
        want = _observation_by_hand(lay, f, p[b], v[b], p_d[b], v_d[b], obs_p[b], obs_v[b], obs_r[b], present[b])
        np.testing.assert_allclose(got[b], want, rtol=1e-6, atol=1e-6)


def test_three_dimensional_scenario_through_every_front_end():
    sc = fe.Scenario(id="Formation-Test3D-v0", formation=fe.triangle(3, m=3),
                     reference=fe.StraightLine((0, 0, 0), (1, 0, 0)),
                     obstacles=(fe.Obstacle((12, 0.2, 0.1), 0.6),), duration=20.0)
    parallel_api_test(fe.parallel_env(sc), num_cycles=30)
    env = fe.FormationEnv(sc, render_mode="rgb_array")
    check_env(env)
    envs = fe.FormationVectorEnv(3, scenario=sc)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, fe.StateLayout(6, 3, 1).dim)
    assert envs.step(np.zeros((3, 6, 3), np.float32))[0].shape == obs.shape


def test_the_aec_env_passes_pettingzoos_api_test_and_steps_like_the_parallel_one():
    sid = "Formation-MovingObstacle-v0"
    api_test(fe.env(sid), num_cycles=20)
    aec, par = fe.env(sid), fe.parallel_env(sid)
    aec.reset(seed=5)
    obs, _ = par.reset(seed=5)
    actions = {a: np.full(2, 0.5 * (k % 3 - 1), np.float32) for k, a in enumerate(par.agents)}
    for agent in aec.agent_iter(max_iter=len(par.agents)):
        aec.step(actions[agent])
    obs, rewards, *_ = par.step(actions)
    for agent in par.agents:
        np.testing.assert_array_equal(aec.observe(agent), obs[agent])
        assert aec.rewards[agent] == rewards[agent]



@pytest.mark.parametrize("seed", [-1, 1.5, "ab", True])
def test_bad_seeds_are_refused_by_name_on_every_front_end(seed):
    sid = "Formation-MovingObstacle-v0"
    makers = [lambda: fe.parallel_env(sid).reset(seed=seed), lambda: fe.FormationEnv(sid).reset(seed=seed),
              lambda: fe.FormationVectorEnv(2, scenario=sid).reset(seed=seed)]
    if not isinstance(seed, (float, str)):
        makers.append(lambda: fe.simulate(sid, fe.make_policy("zero", fe.get_scenario(sid)), seed=seed))
    for make in makers:
        with pytest.raises((fe.InvalidArgumentError, TypeError), match="seed"):
            make()


def test_the_cli_refuses_negative_seeds_and_huge_suites(capsys, tmp_path):
    from formation_env.cli import main

    assert main(["run", "Formation-MovingObstacle-v0", "--seed", "-1", "--out", str(tmp_path)]) == 2
    assert main(["evaluate", "--policies", "zero", "--first-seed", "-5", "--out", str(tmp_path / "e")]) == 2
    assert main(["evaluate", "--policies", "zero", "--seeds", "100000000", "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err
    assert "seed must be None or an int >= 0, got -1" in err and "--first-seed must be >= 0" in err
    assert "at most 2,000,000" in err and "Traceback" not in err


def test_nearest_vehicles_and_agent_id_match_a_hand_computation():
    f = fe.triangle(3)
    lay = fe.ObservationLayout(f, k_obstacles=2, sensing_range=1.6, k_vehicles=3, agent_id=True)
    base = fe.ObservationLayout(f, k_obstacles=2, sensing_range=1.6)
    rng = np.random.default_rng(5)
    B, N, m = 3, f.n_vehicles, 2
    p = f.offsets + rng.normal(scale=0.3, size=(B, N, 2))
    v, p_d = rng.normal(size=(B, N, 2)), f.offsets + rng.normal(size=(B, 1, 2))
    v_d = np.broadcast_to(rng.normal(size=(B, 1, 2)), (B, N, 2))
    obs_p, obs_v = rng.uniform(-3, 3, size=(B, 2, 2)), rng.normal(size=(B, 2, 2))
    obs_r, present = rng.uniform(0.2, 1.0, size=(B, 2)), np.ones((B, 2), bool)
    got = lay.build(p, v, p_d, v_d, obs_p, obs_v, obs_r, present)
    assert got.shape == (B, N, lay.dim) and len(lay.names()) == lay.dim
    assert lay.dim == base.dim + 3 * (2 * m + 1) + N
    np.testing.assert_array_equal(got[..., :base.dim], base.build(p, v, p_d, v_d, obs_p, obs_v, obs_r, present))
    names = lay.names()
    for b in range(B):
        for i in range(N):
            others = sorted((np.linalg.norm(p[b, j] - p[b, i]), j) for j in range(N) if j != i)
            seen = [j for d, j in others if d <= 1.6]
            for slot in range(3):
                at = names.index(f"vehicle_{slot}.rel_position.x")
                cell = got[b, i, at:at + 2 * m + 1]
                if slot < len(seen):
                    j = seen[slot]
                    want = np.r_[p[b, j] - p[b, i], v[b, j] - v[b, i], 1.0]
                else:
                    want = np.zeros(2 * m + 1)
                np.testing.assert_allclose(cell, want, rtol=1e-6, atol=1e-6)
            at = names.index("agent_id.0")
            np.testing.assert_array_equal(got[b, i, at:at + N], np.eye(N)[i])


def test_a_shared_policy_tells_the_vehicles_apart_with_the_new_entries():
    # at reset (no noise) vehicles 1, 3 and 7 of the thesis team see the same observation,
    # though their neighbours lie in different directions; the nearest vehicles tell them apart
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    plain = fe.parallel_env(sc.id, reference_info=False)
    obs, _ = plain.reset(seed=0)
    a = [obs[f"vehicle_{i}"] for i in (1, 3, 7)]
    assert np.array_equal(a[0], a[1]) and np.array_equal(a[1], a[2])
    rich = fe.parallel_env(sc.id, reference_info=False, k_vehicles=3)
    obs, _ = rich.reset(seed=0)
    b = [obs[f"vehicle_{i}"] for i in (1, 3, 7)]
    assert not np.array_equal(b[0], b[1]) and not np.array_equal(b[1], b[2]) and not np.array_equal(b[0], b[2])
    assert rich.observation_space("vehicle_0").shape == (plain.observation_space("vehicle_0").shape[0] + 15,)

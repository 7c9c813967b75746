"""The compiled episode loop against the array code it twins (issue 16, item 1).

Every thesis scenario with its reference preset, 50 seeds of random obstacles, and the other
plans (Nash alone, the zero floor, settings of the smooth layer) run both ways: the array
loop (``simulate(..., compiled=False)``, the policy called step by step) and the kernel
(``compiled=True``). Trajectories, commands, costs, the controller's memory and the metrics
agree to 1e-12 of each array's scale; flags, tasks and counts are equal. The module runs
twice: here with the kernels compiled, and once more in a subprocess with
``NUMBA_DISABLE_JIT=1`` (the same source as plain Python).
"""

from __future__ import annotations

import dataclasses
import functools
import os
import subprocess
import sys
import types
import warnings
from pathlib import Path

import numpy as np
import pytest

import formation_env as fe
from formation_env.compiled import jit, rollout
from formation_env.errors import InvalidArgumentError

#: agreement of positions, costs and metrics, relative to each array's largest entry (at least 1)
TOL = 1e-12
#: agreement of the commands and what integrates or differences them (velocities, the largest
#: command jump): the team QP's Hessian has a condition number up to 1 + 2 obstacle_weight
#: (2e4), so two backward-stable solves of it differ by ~cond * eps = 2e-12 of the command, and
#: the loop carries that on; measured worst over these episodes: 6.2e-12 (u), 2.5e-12 (v)
COMMAND_TOL = 1e-11
COMMAND_KEYS = {"u", "u_nominal", "v", "max_command_jump"}
RANDOM = "Formation-RandomObstacles-v0"
THESIS = [s for s in fe.list_scenarios() if s != RANDOM]


def kernel_as(f, compiled: bool):
    """The kernel ``f`` compiled, or its plain Python function (``f`` itself without numba)."""
    return f if compiled else getattr(f, "py_func", f)


class Recording(fe.NashNSBBCPolicy):
    """The reference's array code, keeping a copy of its memory after every call."""

    def __init__(self, sc, **kw):
        super().__init__(sc, compiled=False, **kw)

    def reset(self):
        super().reset()
        self.memory = []

    def act(self, state):
        out = super().act(state)
        m = self._mem
        self.memory.append({k: m[k].copy() for k in ("side_out", "ref_side_out", "dp", "dv")})
        return out


def close(a, b, what, tol=TOL):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, what
    if a.dtype == bool or np.issubdtype(a.dtype, np.integer):
        assert np.array_equal(a, b), f"{what}: {int((a != b).sum())} entries differ"
        return
    finite = np.isfinite(a)
    assert np.array_equal(finite, np.isfinite(b)) and np.array_equal(a[~finite], b[~finite]), what
    scale = max(1.0, float(np.abs(a[finite]).max(initial=0.0)))
    err = float(np.abs(a[finite] - b[finite]).max(initial=0.0))
    assert err <= tol * scale, f"{what}: off by {err:.3g} (scale {scale:.3g})"


def same_episode(a, b, what):
    for k in ("t", "p", "v", "p_d", "v_d", "u", "u_nominal", "safety_active", "saturated", "obs_p", "obs_present",
              "obs_r", "player_costs", "task_active"):
        close(getattr(a, k), getattr(b, k), f"{what}: {k}", COMMAND_TOL if k in COMMAND_KEYS else TOL)
    assert a.metrics.keys() == b.metrics.keys()
    for k in a.metrics:
        close(a.metrics[k], b.metrics[k], f"{what}: metric {k}", COMMAND_TOL if k in COMMAND_KEYS else TOL)


def compare(sc, policy, seed):
    """Run three ways; check every recorded array, the metrics and (for the reference) the memory.

    The array loop with the policy's array code (the reference), the compiled episode, and for
    the reference the array loop with the compiled step in ``act`` (what the environments call).
    """
    a = fe.simulate(sc, policy, seed, compiled=False)
    arr = list(getattr(policy, "memory", []))         # the array run's memory, step by step
    b = fe.simulate(sc, policy, seed, compiled=True)
    same_episode(a, b, f"{sc.id} seed {seed}, compiled episode")
    if isinstance(policy, Recording):
        stepped = fe.NashNSBBCPolicy(sc, params=policy.params, compiled=True)
        same_episode(a, fe.simulate(sc, stepped, seed, compiled=False), f"{sc.id} seed {seed}, compiled act")
    if isinstance(policy, Recording):
        ep = fe.Episodes(sc, 1, fe.EnvOptions(collision_penalty=0.0, reference_info=False))
        ep.reset(seeds=[seed])
        d = policy.safety_radius(ep.core.obs_radius)
        d = np.zeros((1, ep.core.K)) if d is None else d
        T = b.task_active.shape[2]
        rec = {"p": np.zeros((sc.n_steps + 1, 1) + a.p.shape[1:]), "v": np.zeros((sc.n_steps + 1, 1) + a.p.shape[1:]),
               "u": np.zeros((sc.n_steps, 1) + a.u.shape[1:]), "u_nom": np.zeros((sc.n_steps, 1) + a.u.shape[1:]),
               "active": np.zeros((sc.n_steps, 1, a.u.shape[1]), bool),
               "sat": np.zeros((sc.n_steps, 1, a.u.shape[1]), bool),
               "tasks": np.zeros((sc.n_steps, 1, a.u.shape[1], T), bool), "costs": np.zeros((1, a.u.shape[1]))}
        mem = rollout.run(policy.rollout_plan(), ep.core, sc.n_steps, d, rec)
        if policy.avoid == "leader":
            close(np.stack([m["ref_side_out"][0] for m in arr]), mem["side"][:, 0], f"{sc.id}: kept sides")
            close(np.stack([np.stack([m["dp"][0], m["dv"][0]]) for m in arr]), mem["offset"][:, 0],
                  f"{sc.id}: the shaped reference's offset")
        elif policy.avoid == "all":
            close(np.stack([m["side_out"][0] for m in arr]), mem["side"][:, 0], f"{sc.id}: kept sides")
        close(a.u, rec["u"][:, 0], f"{sc.id}: run() commands", COMMAND_TOL)


def test_the_mode_is_what_the_environment_says():
    assert jit.UNAVAILABLE is None                      # numba is a dependency
    assert jit.JIT == (os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0"))


@pytest.mark.parametrize("sid", THESIS)
def test_every_thesis_scenario_with_its_reference(sid):
    sc = fe.get_scenario(sid)
    policy = Recording(sc, params=fe.NASH_NSB_PRESETS[sc.reference_policy])
    assert policy.rollout_plan() is not None
    compare(sc, policy, 0)


@pytest.mark.parametrize("seed", range(50))
def test_random_obstacles(seed):
    sc = fe.get_scenario(RANDOM)
    compare(sc, Recording(sc), seed)


VARIANTS = {
    "nash alone": ("Formation-OncomingBigObstacle-v0", dict(avoid="none")),
    "leader, feed-forward to the leader only": ("Formation-StaticObstacleLeader-v0",
                                                dict(avoid="leader", broadcast_reference_acceleration=False)),
    "no clusters, no team sides": ("Formation-TwoObstaclesSideBySide-v1",
                                   dict(nsb=fe.NSBParams(enclose_clusters=False, team_sides=False))),
    "the thesis's level, no push": ("Formation-StaticObstacle-v0",
                                    dict(nsb=fe.NSBParams(level="thesis", min_slide=0.0))),
    "vehicles not obstacles, no saturation": ("Formation-TwoObstaclesInLine-v0",
                                              dict(vehicle_safety_distance=None, saturate=False)),
}


@pytest.mark.parametrize("name", VARIANTS)
def test_settings_of_the_reference(name):
    sid, changes = VARIANTS[name]
    sc = fe.get_scenario(sid)
    policy = Recording(sc, params=dataclasses.replace(fe.NashNSBParams(), **changes))
    compare(sc, policy, 3)


@pytest.mark.parametrize("sid", ["Formation-Free-v0", "Formation-AppearingBigObstacle-v0", RANDOM])
def test_the_zero_floor(sid):
    sc = fe.get_scenario(sid)
    policy = fe.make_policy("zero", sc)
    assert policy.rollout_plan().mode == "zero"
    compare(sc, policy, 5)


def test_a_batch_of_seeds_equals_each_seed_alone():
    sc = fe.get_scenario(RANDOM)
    policy = fe.NashNSBBCPolicy(sc)
    rows = fe.simulate_batch(sc, policy, [4, 9, 4], compiled=True)
    for seed, row in zip([4, 9, 4], rows, strict=True):
        alone = fe.simulate(sc, policy, seed, compiled=True)
        for k in ("p", "u", "task_active", "player_costs"):
            assert np.array_equal(getattr(row, k), getattr(alone, k))
        assert row.metrics == alone.metrics


def test_the_default_runs_compiled_where_a_plan_exists(monkeypatch):
    """compiled=None takes the kernel for a plan (and the array loop for a policy without one)."""
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    calls = []
    real = rollout.run
    monkeypatch.setattr(rollout, "run", lambda *a: calls.append(1) or real(*a))
    fe.simulate(sc, fe.NashNSBBCPolicy(sc))
    assert calls == ([1] if jit.JIT else [])          # plain-Python kernels are not the default
    fe.simulate(sc, fe.make_policy("nash-nsb-thesis", sc))       # the switched layer has no plan
    fe.simulate(sc, lambda s: np.zeros((s.shape[0], 10, 2)))
    assert len(calls) == (1 if jit.JIT else 0)


def test_what_has_no_plan_is_refused_when_insisted_on():
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    with pytest.raises(InvalidArgumentError, match="offers no compiled plan"):
        fe.simulate(sc, fe.make_policy("nash-nsb-thesis", sc), compiled=True)
    with pytest.raises(InvalidArgumentError, match="one policy shared by every row"):
        fe.simulate_batch(sc, [fe.NashNSBBCPolicy(sc)], [0], compiled=True)
    with pytest.raises(InvalidArgumentError, match="compiled must be True, False or None"):
        fe.simulate(sc, fe.NashNSBBCPolicy(sc), compiled="yes")

    class Changed(fe.NashNSBBCPolicy):
        def _act(self, arr):
            return super()._act(arr)

    assert Changed(sc).rollout_plan() is None           # a subclass changing the law steps the array code


def test_a_command_beyond_the_bound_is_refused_as_by_the_array_loop():
    sc = fe.get_scenario("Formation-OncomingBigObstacle-v0")
    sc = dataclasses.replace(sc, u_max=0.5)
    policy = fe.NashNSBBCPolicy(sc, saturate=False)
    msgs = []
    for compiled in (False, True):
        with pytest.raises(InvalidArgumentError, match="outside the bound") as exc:
            fe.simulate(sc, policy, compiled=compiled)
        msgs.append(str(exc.value))
    assert msgs[0] == msgs[1]


def test_without_numba_the_array_loop_runs_and_says_so(monkeypatch):
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    monkeypatch.setattr(jit, "UNAVAILABLE", "numba is not installed (test)")
    monkeypatch.setattr(jit, "_warned_missing", False)
    with pytest.warns(RuntimeWarning, match="numba is not installed"):
        fe.simulate(sc, fe.NashNSBBCPolicy(sc))
    with warnings.catch_warnings():
        warnings.simplefilter("error")                  # once per process
        fe.simulate(sc, fe.NashNSBBCPolicy(sc))
    with pytest.raises(InvalidArgumentError, match="compiled=True: numba is not installed"):
        fe.simulate(sc, fe.NashNSBBCPolicy(sc), compiled=True)


def test_a_changed_source_drops_the_cached_kernels(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    (cache / "a.f-1.py311.nbi").write_text("index")
    jit._drop_stale_cache(tmp_path)
    assert not (cache / "a.f-1.py311.nbi").exists()      # no digest yet: dropped
    (cache / "a.f-1.py311.nbi").write_text("index")
    jit._drop_stale_cache(tmp_path)
    assert (cache / "a.f-1.py311.nbi").exists()          # unchanged sources: kept
    (tmp_path / "a.py").write_text("x = 2\n")
    jit._drop_stale_cache(tmp_path)
    assert not (cache / "a.f-1.py311.nbi").exists()      # one source changed: dropped


@pytest.mark.skipif(not jit.JIT, reason="this is the plain-Python run already")
def test_the_same_checks_with_the_kernels_as_plain_python():
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    here = Path(__file__)
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(here)],
                         cwd=here.parents[1], env=env, capture_output=True, text=True, timeout=1800)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert " passed" in out.stdout and "failed" not in out.stdout


def test_the_compiled_act_keeps_the_memory_rules():
    """Calls at the same time repeat, later ones advance, earlier ones restart, as in the array code."""
    sc = fe.get_scenario("Formation-StaticObstacleLeader-v0")
    env = fe.parallel_env(sc.id)
    env.reset(seed=1)
    states = []
    ref = fe.NashNSBBCPolicy(sc, compiled=True)
    for _ in range(120):                                  # up to the obstacle, the reference shaped
        s = env.state()
        states.append(s)
        u = ref(s)
        env.step({a: u[i].astype(np.float32) for i, a in enumerate(env.agents)})
    calls = [0, 1, 1, 2, 3, 60, 61, 61, 119, 5, 6, 7]       # repeat, advance, restart
    out = {}
    for compiled in (False, True):
        pol = fe.NashNSBBCPolicy(sc, compiled=compiled)
        out[compiled] = np.stack([pol(states[k]) for k in calls])
        batch = np.stack([states[k] for k in (3, 60, 119)])
        out[compiled, "batch"] = np.stack([pol(batch), pol(batch)])
    close(out[False], out[True], "single calls", COMMAND_TOL)
    close(out[False, "batch"], out[True, "batch"], "batched calls", COMMAND_TOL)


def test_compiled_act_is_refused_where_it_has_no_law():
    sc = fe.get_scenario("Formation-StaticObstacle-v0")
    env = fe.parallel_env(sc.id)
    env.reset(seed=0)
    with pytest.raises(InvalidArgumentError, match="no compiled law"):
        fe.NashNSBBCPolicy(sc, params=fe.NASH_NSB_PRESETS["nash-nsb-thesis"], compiled=True)(env.state())
    with pytest.raises(fe.ArgumentTypeError, match="compiled must be True, False or None"):
        fe.NashNSBBCPolicy(sc, compiled="yes")


def test_a_compile_without_a_cache_is_announced_once(tmp_path, monkeypatch, capsys):
    if not jit.JIT:
        pytest.skip("nothing is compiled with NUMBA_DISABLE_JIT")
    src = tmp_path / "kern.py"
    src.write_text("def loop():\n    pass\n")
    namespace = {}
    exec(compile(src.read_text(), str(src), "exec"), namespace)

    # what announce_compile reads of a dispatcher
    Kernel = types.SimpleNamespace(__name__="loop", signatures=[], py_func=namespace["loop"])

    monkeypatch.setattr(jit, "_announced", set())
    jit.announce_compile(Kernel)
    jit.announce_compile(Kernel)
    assert capsys.readouterr().err.count("compiling the reference's kernels (kern.loop) once") == 1
    (tmp_path / "__pycache__").mkdir()
    (tmp_path / "__pycache__" / "kern.loop-1.py311.nbi").write_text("")
    monkeypatch.setattr(jit, "_announced", set())
    jit.announce_compile(Kernel)                         # cached on disk: nothing to say
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("thesis", [False, True], ids=["default", "thesis level"])
@pytest.mark.parametrize("compiled", [True, False], ids=["jit", "python"])
def test_the_smooth_layers_screen_passes_only_rows_the_full_layer_leaves_alone(compiled, thesis):
    """The kernel's shortcut decides nothing: a row its screen (``_nothing_binds``) passes comes
    out of the full layer unchanged (the nominal command, no task in charge, no side kept), and
    ``smooth_command`` gives the full layer's bits on every row. The screen passes most clear
    rows, so it saves work; the rows drawn also include many the layer changes."""
    from formation_env.compiled import smooth_nsb as kern
    from formation_env.control.nsb_smooth import ENCLOSING_PULL, NEWTON_STEPS

    plain = functools.partial(kernel_as, compiled=compiled)
    screen, full, command = plain(kern._nothing_binds), plain(kern._full_command), plain(kern.smooth_command)
    rng = np.random.default_rng(int(thesis))
    N, K, m = 6, 3, 2
    I, J = (x.astype(np.int64) for x in np.triu_indices(N, 1))
    k_p, k_d, gap, vdist = 4.0, 4.0, 0.5, 0.5
    passed = changed = 0
    for _ in range(300):
        p = rng.normal(size=(N, m)) * rng.choice([0.4, 3.0, 6.0])
        v, u = rng.normal(size=(1, m)) + 0.1 * rng.normal(size=(N, m)), 0.3 * rng.normal(size=(N, m))
        obs_p, obs_v = rng.uniform(-1, 1, (K, m)) * rng.choice([8.0, 30.0]), rng.normal(size=(K, m)) * 0.3
        present, d = rng.random(K) < 0.8, rng.uniform(0.5, 2.0, K)
        side_prev = rng.choice([-1.0, 0.0, 1.0], (N, K + N))
        slots = p + rng.normal(size=(N, m)) * rng.choice([1e-3, 0.3])   # near (the slot test decides) or not
        settings = (k_p, k_d, thesis, 0.5, 1e4, 100.0, True, gap, True, vdist, I, J, ENCLOSING_PULL, NEWTON_STEPS)
        out, active, side = full(p, v, u, obs_p, obs_v, present, d, side_prev, *settings)
        untouched = np.array_equal(out, u) and not active.any() and not side.any()
        if screen(p, v, u, slots, obs_p, obs_v, present, d, k_p, k_d, True, gap, vdist):
            assert untouched
            passed += 1
        changed += not untouched
        got = np.empty((N, m)), np.empty((N, K + N), np.bool_), side_prev.copy()
        command(p, v, u, slots, obs_p, obs_v, present, d, side_prev, *settings, *got)
        for a, b in zip(got, (out, active, side), strict=True):
            np.testing.assert_array_equal(a, b)
    assert passed >= 60 and changed >= 60, (passed, changed)


@pytest.mark.parametrize("compiled", [True, False], ids=["jit", "python"])
def test_the_screen_never_passes_a_command_that_is_not_finite(compiled):
    """A NaN or infinite nominal command goes to the full layer, whether the screen's test about
    an obstacle runs (it fails on such a command) or no obstacle is present (the screen checks the
    commands itself), with and without vehicle pairs; the same row with a finite command passes."""
    from formation_env.compiled import smooth_nsb as kern

    screen = kernel_as(kern._nothing_binds, compiled)
    N, m = 4, 2
    p = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0], [3.0, 3.0]])
    v, slots = np.zeros((N, m)), p.copy()
    obs_p, obs_v, d = np.array([[40.0, 40.0]]), np.zeros((1, m)), np.array([1.0])
    for present in (np.array([True]), np.array([False])):
        for vdist in (0.5, -1.0):
            args = (obs_p, obs_v, present, d, 4.0, 4.0, True, 0.5, vdist)
            assert screen(p, v, np.zeros((N, m)), slots, *args)
            for bad in (np.nan, np.inf, -np.inf):
                u = np.zeros((N, m))
                u[2, 1] = bad
                assert not screen(p, v, u, slots, *args), (present, vdist, bad)


@pytest.mark.parametrize("compiled", [True, False], ids=["jit", "python"])
def test_the_pair_screen_decides_as_the_per_pair_test(compiled):
    """The screen's passes over every pair of vehicles (``_no_pair_binds``) and every vehicle about
    an obstacle (``_no_vehicle_binds``), written out to vectorise, decide exactly as the one-task
    test ``_cannot_bind`` called task by task, the route they replaced, also within rounding of the
    threshold (a pair placed at ``sigma = d + reach / k_p``)."""
    from formation_env.compiled import smooth_nsb as kern

    plain = functools.partial(kernel_as, compiled=compiled)
    pairs, points, one = plain(kern._no_pair_binds), plain(kern._no_vehicle_binds), plain(kern._cannot_bind)
    rng = np.random.default_rng(3)
    k_p, k_d, d = 4.0, 4.0, 0.5
    seen = {True: 0, False: 0}
    for trial in range(400):
        N, m = int(rng.integers(2, 8)), int(rng.integers(1, 4))
        p = rng.normal(size=(N, m)) * rng.choice([0.5, 3.0, 10.0])
        v, u = 0.05 * rng.normal(size=(N, m)), 0.05 * rng.normal(size=(N, m))
        if trial % 2:                  # the last pair just at the threshold, a rounding either side
            gap = p[-1] - p[0]
            reach = k_d * np.abs(v[-1] - v[0]).sum() + np.abs(u[-1] - u[0]).sum()
            sigma = d + reach / k_p + rng.choice([-1, 1]) * rng.uniform(0, 1e-8)
            p[-1] = p[0] + gap / np.linalg.norm(gap) * sigma
        each = all(one(p, v, i, p, v, j, d, float(np.abs(u[i] - u[j]).sum()), k_p, k_d)
                   for i in range(N) for j in range(i + 1, N))
        got = pairs(p, v, u, d, k_p, k_d)
        assert bool(got) == each, trial
        seen[each] += 1
        # and every vehicle about one point: vehicle 0's state, moved to vehicle 0's threshold
        c_p, c_v = p[-1].copy(), v[-1] + 0.01
        each = all(one(p[:-1], v[:-1], i, c_p[None], c_v[None], 0, d, float(np.abs(u[i]).sum()), k_p, k_d)
                   for i in range(N - 1))
        assert bool(points(p[:-1], v[:-1], u[:-1], c_p[None], c_v[None], 0, d, k_p, k_d)) == each, trial
        seen[each] += 1
    assert min(seen.values()) >= 200, seen


@pytest.mark.parametrize("compiled", [True, False], ids=["jit", "python"])
def test_the_slot_test_passes_only_teams_the_per_pair_test_passes(compiled):
    """``_pairs_clear_by_slots`` (from each vehicle's distance to its slot) is sufficient for
    the per-pair test: whenever it passes, ``_no_pair_binds`` and ``_cannot_bind`` of every pair
    pass, also for teams scaled to just inside its threshold (the two largest ``a_i`` summing to
    ``k_p (D - d)`` less 1e-5 of it); it passes most teams sitting in their slots; and a NaN fails it."""
    from formation_env.compiled import smooth_nsb as kern

    plain = functools.partial(kernel_as, compiled=compiled)
    slot_test, pairs, one = plain(kern._pairs_clear_by_slots), plain(kern._no_pair_binds), plain(kern._cannot_bind)
    rng = np.random.default_rng(11)
    k_p, k_d, d = 4.0, 4.0, 0.5
    passed = near = 0
    for trial in range(600):
        N, m = int(rng.integers(2, 11)), int(rng.integers(1, 4))
        slots = rng.permutation(N)[:, None] * rng.uniform(0.8, 2.0) + np.zeros((N, m))   # a line of slots
        slots += rng.uniform(-30, 30, m)                                               # anywhere
        e, dv, u = (rng.normal(size=(N, m)) for _ in range(3))
        D = np.sqrt(min(((slots[i] - slots[j]) ** 2).sum() for i in range(N) for j in range(i + 1, N)))
        a = k_p * np.abs(e).sum(1) + k_d * np.abs(dv - dv[0]).sum(1) + np.abs(u).sum(1)
        top = np.sort(a)[-2:].sum()
        scale = k_p * (D - d) / top * (1 - 1e-5 if trial % 3 == 0 else rng.uniform(0.05, 3.0))
        near += trial % 3 == 0
        p, v, u = slots + scale * e, 1.0 + scale * dv, scale * u
        got = bool(slot_test(p, v, u, slots, d, k_p, k_d))
        if got:
            passed += 1
            assert pairs(p, v, u, d, k_p, k_d), trial
            assert all(one(p, v, i, p, v, j, d, float(np.abs(u[i] - u[j]).sum()), k_p, k_d)
                       for i in range(N) for j in range(i + 1, N)), trial
        if trial % 3 == 0:
            assert got, trial                          # just inside the threshold, beyond the margin
    assert passed >= 250 and near == 200, (passed, near)
    p = slots.copy()
    p[0, 0] = np.nan
    assert not slot_test(p, v, u, slots, d, k_p, k_d)
    assert not slot_test(slots, v, np.full_like(u, np.inf), slots, d, k_p, k_d)


@pytest.mark.parametrize("compiled", [True, False], ids=["jit", "python"])
def test_the_block_solve_gives_the_dense_cholesky_bits(compiled):
    """The team QP's Newton step, solved block by block (``_blocks``, ``_block_solve``), equals the
    dense Cholesky solve of the whole Hessian bit for bit, and its blocks are the connected
    components of the binding pairs (scipy's, a second route), vehicles with nothing binding left out.
    Hessians built as ``solve`` builds them, from random binding sets of 2-14 vehicles."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from formation_env.compiled import smooth_nsb as kern

    plain = functools.partial(kernel_as, compiled=compiled)
    blocks, block_solve, dense = plain(kern._blocks), plain(kern._block_solve), plain(kern._cholesky_solve)
    rng = np.random.default_rng(7)
    m, lone = 2, 0
    for _ in range(150):
        N, T = int(rng.integers(2, 15)), int(rng.integers(1, 4))
        I, J = (x.astype(np.int64) for x in np.triu_indices(N, 1))
        w_o = rng.choice([0.0, 1e4, 1e2], (N, T))
        gap_o = np.where(rng.random((N, T)) < 0.25, rng.uniform(0.0, 2.0, (N, T)), 0.0)
        gap_v = np.where(rng.random(I.size) < rng.choice([0.02, 0.1, 0.3]), rng.uniform(0.0, 2.0, I.size), 0.0)
        r_o = rng.normal(size=(N, T, m))
        r_o /= np.linalg.norm(r_o, axis=2, keepdims=True)
        r_v = rng.normal(size=(I.size, m))
        r_v /= np.linalg.norm(r_v, axis=1, keepdims=True)
        H = np.eye(N * m)
        for i, t in zip(*np.nonzero((gap_o > 0) & (w_o > 0)), strict=True):
            H[i * m:(i + 1) * m, i * m:(i + 1) * m] += w_o[i, t] * np.outer(r_o[i, t], r_o[i, t])
        for p in np.flatnonzero(gap_v > 0):
            for a, b, s in ((I[p], I[p], 1.0), (J[p], J[p], 1.0), (I[p], J[p], -1.0), (J[p], I[p], -1.0)):
                H[a * m:(a + 1) * m, b * m:(b + 1) * m] += s * 100.0 * np.outer(r_v[p], r_v[p])
        g = rng.normal(size=N * m)
        n = N * m
        order, starts = np.full(N, -1), np.full(N + 1, -1)
        n_blocks = blocks(gap_o, w_o, gap_v, I, J, np.empty(N, np.int64), np.empty(N, np.bool_), order, starts)
        starts = starts[:n_blocks + 1]
        binding = gap_v > 0
        n_comp, label = connected_components(coo_matrix((np.ones(binding.sum()), (I[binding], J[binding])),
                                                        shape=(N, N)), directed=False)
        involved = ((gap_o > 0) & (w_o > 0)).any(axis=1)
        involved[I[binding]] = involved[J[binding]] = True
        want = sorted(tuple(np.flatnonzero((label == c) & involved)) for c in range(n_comp))
        got = sorted(tuple(order[starts[b]:starts[b + 1]]) for b in range(starts.size - 1))
        assert got == [w for w in want if w], (N, got, want)
        assert all(np.all(np.diff(b) > 0) for b in got)          # members ascending
        lone += (~involved).sum()
        step, want_step = np.empty(n), np.empty(n)
        kept = H.copy()
        block_solve(H, g, order, starts, n_blocks, m, np.empty(n, np.int64), np.empty((n, n)), np.empty(n),
                    np.empty(n), step)
        np.testing.assert_array_equal(H, kept)                  # the Hessian is read, not overwritten
        dense(H.copy(), g, n, want_step)
        np.testing.assert_array_equal(step, want_step)
    assert lone > 100                                         # vehicles outside every block were drawn

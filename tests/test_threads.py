"""Threads are what the code says.

BLAS: as asked inside a big batch's step or policy call, unchanged after. Compiled kernels: a
big batch split across the threads asked for, with the same bits as one thread, in a forked
child too.
"""

import multiprocessing
import threading

import numpy as np
import pytest
from threadpoolctl import threadpool_info

import formation_env as fe
import formation_env.control.nsb as nsb
from formation_env import threads
from formation_env.compiled.jit import JIT
from formation_env.sim.core import BatchCore
from formation_env.threads import PIN_ROWS, SPLIT_ROWS, kernel_limit, kernel_threads, over_rows

SID = "Formation-MovingObstacle-v0"


def blas_threads() -> list[int]:
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


@pytest.fixture
def seen(monkeypatch):
    """The BLAS threads in force inside BatchCore.step and the obstacle layer, call by call."""
    out = {"core": [], "layer": []}
    step, layer = BatchCore.step, nsb.nsb_command

    def core_step(self, u):
        out["core"].append(blas_threads())
        return step(self, u)

    def layer_call(*a, **k):
        out["layer"].append(blas_threads())
        return layer(*a, **k)

    monkeypatch.setattr(BatchCore, "step", core_step)
    monkeypatch.setattr("formation_env.control.nash_nsb.nsb_command", layer_call)
    return out


def test_a_big_batch_steps_on_one_blas_thread_and_gives_the_setting_back(seen):
    if not blas_threads():
        pytest.skip("no BLAS that threadpoolctl can see")
    before = blas_threads()
    env = fe.FormationVectorEnv(PIN_ROWS, scenario=SID, reference_info=True, blas_threads=1)
    env._ep.reference.blas_threads = 1
    env._ep.reference.compiled = False      # its array code: the compiled step calls no BLAS
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, np.float32))
    assert seen["core"] and all(t == [1] * len(t) for t in seen["core"])
    assert seen["layer"] and all(t == [1] * len(t) for t in seen["layer"])   # the reference of the infos
    assert blas_threads() == before


def test_small_batches_and_none_leave_blas_alone(seen):
    if not blas_threads():
        pytest.skip("no BLAS that threadpoolctl can see")
    before = blas_threads()
    env = fe.FormationVectorEnv(2, scenario=SID, blas_threads=1)             # too small to pin
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, np.float32))
    big = fe.FormationVectorEnv(PIN_ROWS, scenario=SID)                 # the default: None
    big.reset(seed=0)
    big.step(np.zeros(big.action_space.shape, np.float32))
    assert all(t == before for t in seen["core"])


def test_a_policy_call_on_many_states_is_pinned_and_can_be_given_more(seen):
    if not blas_threads():
        pytest.skip("no BLAS that threadpoolctl can see")
    before = blas_threads()
    sc = fe.get_scenario(SID)
    env = fe.FormationVectorEnv(PIN_ROWS, scenario=SID)
    states, _ = env.reset(seed=0)
    policy = fe.NashNSBBCPolicy(sc, compiled=False)                     # the compiled step calls no BLAS
    policy.act(states)
    assert seen["layer"][-1] == before                                  # the default leaves BLAS alone
    policy.blas_threads = 1
    policy(states)
    assert seen["layer"][-1] == [1] * len(before)
    policy.blas_threads = None
    policy.act(states)
    assert seen["layer"][-1] == before
    assert blas_threads() == before


def test_bad_thread_counts_are_refused():
    for name in ("blas_threads", "kernel_threads"):
        for bad in (0, 1.5, "2", True):
            with pytest.raises((TypeError, ValueError), match=name):
                fe.EnvOptions(**{name: bad})
    policy = fe.NashNSBBCPolicy(SID)
    for name in ("blas_threads", "kernel_threads"):
        for bad in (0, 1.5, "2", True):
            with pytest.raises((TypeError, ValueError), match=name):       # refused when set, not at a call
                setattr(policy, name, bad)
        setattr(policy, name, 2)
        assert getattr(policy, name) == 2
        setattr(policy, name, None)
    with pytest.raises(ValueError, match="kernel_threads"):
        with kernel_limit(0):
            pass


# ---------------------------------------------------------------- compiled kernels split by rows
needs_jit = pytest.mark.skipif(not JIT, reason="kernels run as plain Python: batches are not split")


def test_over_rows_covers_every_row_once_in_contiguous_blocks_at_the_same_time():
    for rows in (1, SPLIT_ROWS - 1, SPLIT_ROWS, 3 * SPLIT_ROWS + 7):
        for n in (1, 2, 3):
            split = JIT and n > 1 and rows >= SPLIT_ROWS
            want = min(n, rows // (SPLIT_ROWS // 2)) if split else 1
            together = threading.Barrier(want, timeout=20)       # broken unless every block runs at once
            seen = []

            def work(lo, hi, seen=seen, together=together):
                together.wait()
                seen.append((lo, hi))
            with kernel_limit(n):
                over_rows(work, rows)
            seen.sort()
            assert len(seen) == want
            assert seen[0][0] == 0 and seen[-1][1] == rows
            assert all(a[1] == b[0] for a, b in zip(seen, seen[1:], strict=False))


def test_a_policy_inside_a_step_takes_the_steps_threads_and_its_own_wins():
    assert kernel_threads() == threads.usable_cpus()               # nothing set: every usable CPU
    with kernel_limit(3):
        assert kernel_threads() == 3
        with kernel_limit(None):                                   # a policy's None: as set around it
            assert kernel_threads() == 3
        with kernel_limit(1):
            assert kernel_threads() == 1
        assert kernel_threads() == 3
    assert kernel_threads() == threads.usable_cpus()


def test_an_error_in_a_block_is_raised_after_every_block_ended():
    ended = []

    def work(lo, hi):
        if lo > 0:
            raise RuntimeError("block failed")
        ended.append(lo)
    with kernel_limit(2), pytest.raises(RuntimeError, match="block failed"):
        over_rows(work, 2 * SPLIT_ROWS)
    assert ended == [0]


@pytest.fixture
def blocks(monkeypatch):
    """The row blocks the reference's kernel (``"policy"``) and the core's (``"core"``) ran on."""
    out = {"policy": [], "core": []}

    def spy(kind):
        def split(work, rows):
            def block(lo, hi):
                out[kind].append(hi - lo)
                work(lo, hi)
            over_rows(block, rows)
        return split
    monkeypatch.setattr("formation_env.control.nash_nsb.over_rows", spy("policy"))
    monkeypatch.setattr("formation_env.sim.fastpaths.over_rows", spy("core"))
    return out


@needs_jit
def test_a_split_policy_call_gives_one_threads_bits(blocks):
    env = fe.FormationVectorEnv(SPLIT_ROWS + 100, scenario=SID)
    states, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    one, two = fe.NashNSBBCPolicy(SID), fe.NashNSBBCPolicy(SID)
    one.kernel_threads, two.kernel_threads = 1, 2
    active = 0
    for _ in range(60):      # random actions scatter the team: rows of every kind, the memory carried
        a, b = one.act(states), two.act(states)
        for field in ("u", "u_nominal", "safety_active", "saturated", "task_active"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
        active += int(b.safety_active.any(axis=1).sum())
        states = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))[0]
    assert sorted(set(blocks["policy"])) == [(SPLIT_ROWS + 100) // 2, SPLIT_ROWS + 100]
    assert active > 100                                   # the smooth layer had tasks in charge, not only the screen


@needs_jit
def test_a_split_env_step_gives_one_threads_bits(blocks):
    runs = []
    for n in (1, 2):
        env = fe.FormationVectorEnv(SPLIT_ROWS + 3, scenario="Formation-RandomObstacles-v0", reference_info=True,
                                    kernel_threads=n)
        obs, _ = env.reset(seed=5)
        rng = np.random.default_rng(1)
        out = [obs]
        for _ in range(40):
            obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            out += [obs, r, term, trunc, info["reference_action"], info["vehicle_clearance"], info["cost_formation"]]
        runs.append(out)
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)
    for kind in ("policy", "core"):                      # the infos' reference was split with the step
        assert sorted(set(blocks[kind])) == [(SPLIT_ROWS + 3) // 2, (SPLIT_ROWS + 3) - (SPLIT_ROWS + 3) // 2,
                                             SPLIT_ROWS + 3]


def _child(queue):
    with kernel_limit(2):
        seen = []
        over_rows(lambda lo, hi: seen.append(hi - lo), 2 * SPLIT_ROWS)
    queue.put(sorted(seen))


@needs_jit
def test_a_forked_child_splits_batches_with_its_own_threads():
    with kernel_limit(2):
        over_rows(lambda lo, hi: None, 2 * SPLIT_ROWS)        # the parent's pool exists
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_child, args=(queue,))
    child.start()
    child.join(60)
    alive = child.is_alive()
    if alive:
        child.kill()
    assert not alive, "the forked child hung on the parent's thread pool"
    assert child.exitcode == 0 and queue.get(timeout=5) == [SPLIT_ROWS, SPLIT_ROWS]

"""BLAS threads are what the code says: as asked inside a big batch's step or policy call, unchanged after."""

import numpy as np
import pytest
from threadpoolctl import threadpool_info

import formation_env as fe
import formation_env.control.nsb as nsb
from formation_env.sim.core import BatchCore
from formation_env.threads import PIN_ROWS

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
    for bad in (0, 1.5, "2", True):
        with pytest.raises((TypeError, ValueError), match="blas_threads"):
            fe.EnvOptions(blas_threads=bad)

"""The vector env's three autoreset modes, against each other and a single env; TorchRL on both envs."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import formation_env as fe

SID = "Formation-MovingObstacle-v0"
STEPS = 5          # a short truncation, so episodes end within a test


def vec(mode, num_envs=3, **kw):
    return gym.make_vec(SID, num_envs=num_envs, vectorization_mode="vector_entry_point", autoreset_mode=mode,
                        max_episode_steps=STEPS, reference_info=False, **kw)


def actions(env, k):
    return np.random.default_rng(k).uniform(-1, 1, env.action_space.shape) * 2.0


def test_same_step_ends_and_restarts_in_one_step_where_next_step_takes_two():
    nxt, same = vec(AutoresetMode.NEXT_STEP), vec("SameStep")
    assert same.unwrapped.autoreset_mode == AutoresetMode.SAME_STEP == same.metadata["autoreset_mode"]
    o1, _ = nxt.reset(seed=7)
    o2, _ = same.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    for k in range(STEPS):
        a = actions(nxt, k)
        o1, r1, te1, tr1, i1 = nxt.step(a)
        o2, r2, te2, tr2, i2 = same.step(a)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(tr1, tr2)
    assert tr2.all() and "final_obs" in i2 and i2["_final_obs"].all()
    np.testing.assert_array_equal(i2["final_obs"], o1)          # next-step's last observation
    np.testing.assert_array_equal(i2["final_info"]["vehicle_rewards"], i1["vehicle_rewards"])
    o1, r1, te1, tr1, _ = nxt.step(actions(nxt, 99))           # next-step restarts now: reward 0
    assert not tr1.any() and (r1 == 0).all()
    np.testing.assert_array_equal(o2, o1)                      # same-step had restarted already
    o2, *_ = same.step(actions(nxt, 5))
    assert "final_obs" not in _[-1]


def test_disabled_waits_for_a_masked_reset_and_refuses_to_step_an_ended_env():
    env, single = vec("Disabled"), gym.make(SID, max_episode_steps=STEPS, reference_info=False)
    env.reset(seed=3)
    for k in range(STEPS):
        obs, _, _, truncated, infos = env.step(actions(env, k))
    assert truncated.all() and "final_obs" not in infos
    ended = obs.copy()
    with pytest.raises(fe.InvalidArgumentError, match=r"have ended and autoreset_mode is DISABLED.*reset_mask"):
        env.step(actions(env, 0))
    mask = np.array([False, True, False])
    obs, _ = env.reset(seed=20, options={"reset_mask": mask})
    np.testing.assert_array_equal(obs[~mask], ended[~mask])    # the others stay where they ended
    first, _ = single.reset(seed=21)                           # row 1 of seed 20: seed 21, as in every mode
    np.testing.assert_array_equal(obs[1], first)
    with pytest.raises(fe.InvalidArgumentError, match=r"sub-envs \[0, 2\] have ended"):
        env.step(actions(env, 0))
    env.reset(options={"reset_mask": ~mask})
    env.step(actions(env, 0))


def test_bad_modes_and_masks_are_refused():
    with pytest.raises(fe.InvalidArgumentError, match="autoreset_mode must be one of"):
        vec("Sometimes")
    env = vec("Disabled")
    env.reset(seed=0)
    with pytest.raises(TypeError, match=r"reset_mask'\] must be a bool array of shape \(3,\)"):
        env.reset(options={"reset_mask": [1, 0, 1]})
    with pytest.raises(TypeError, match=r"reset_mask'\] must be a bool array of shape \(3,\)"):
        env.reset(options={"reset_mask": np.ones(2, bool)})
    with pytest.raises(fe.InvalidArgumentError, match="reset"):     # no masks where rows restart by themselves
        vec("NextStep").reset(options={"reset_mask": np.ones(3, bool)})


def test_an_unknown_keyword_says_so_in_pythons_words_too():
    # wrappers that retry without an argument the env does not take match on Python's wording
    with pytest.raises(TypeError, match="unexpected keyword argument 'frameskip'"):
        gym.make(SID, frameskip=1)


def test_torchrl_wraps_the_gym_env_by_id_and_the_vector_env():
    pytest.importorskip("torchrl")
    from torchrl.envs import GymEnv, GymWrapper
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(SID)                 # TorchRL passes frameskip=1 and retries without it
    check_env_specs(env)
    batched = GymWrapper(vec("Disabled"))
    assert tuple(batched.batch_size) == (3,)
    check_env_specs(batched)
    rollout = batched.rollout(3 * STEPS, break_when_any_done=False)
    assert rollout.shape == (3, 3 * STEPS)
    assert int(rollout["next", "done"].sum()) == 3 * 3        # every row ended three times and went on

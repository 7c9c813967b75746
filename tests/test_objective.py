"""The training objective, checked: under every shipped config, the reference beats the floors."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import formation_env as fe  # noqa: E402
from train import objective  # noqa: E402
from train.adapters import FormationSB3VecEnv  # noqa: E402
from train.rllib_run import RLlibConfig  # noqa: E402
from train.run import TrainConfig, train  # noqa: E402

CONFIGS = sorted((Path(__file__).resolve().parents[1] / "train" / "configs").glob("*.json"))


def _config(path):
    data = json.loads(path.read_text())
    return RLlibConfig.from_file(path) if data.get("library") == "rllib" else TrainConfig.from_file(path)


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_every_shipped_config_passes_the_objective_check(path):
    cfg = _config(path)
    aim = objective.check_config(cfg)
    assert aim.passed, aim.summary()
    if aim.collision_penalty == 0.0:
        # unpriced only where the reference touches nothing: the action-unit sanity benchmark
        # (docs/rl/free_sanity.md), the LQ law alone on Free
        assert cfg.scenario == "Formation-Free-v0" and aim.contact_steps[aim.reference] == 0
        return
    # priced: one contact vehicle-step costs more than the reference's costliest episode, so
    # nothing that touches anything can return more than the reference did there
    assert aim.collision_penalty > aim.largest_reference_cost
    for floor in objective.FLOORS:
        if aim.contact_steps[floor]:
            assert aim.returns[floor] <= -aim.collision_penalty * aim.contact_steps[floor] + 1e-9


def test_log_cost_lets_crashing_win_and_a_run_on_it_is_refused(tmp_path):
    aim = objective.check("Formation-RandomObstacles-v0", "log_cost", 10.0)
    assert not aim.passed
    assert aim.returns["nash"] > aim.returns[aim.reference] and aim.contact_steps["nash"] > 0
    cfg = TrainConfig(scenario="Formation-RandomObstacles-v0", reward="log_cost", collision_penalty=10.0,
                      num_envs=2, total_steps=64, eval_every=64, checkpoint_every=64, eval_seeds=[10_000],
                      algo_kwargs={"n_steps": 32, "batch_size": 64})
    with pytest.raises(fe.InvalidArgumentError, match="a floor beats the reference") as err:
        train(cfg, tmp_path / "refused")
    assert "nash" in str(err.value) and not (tmp_path / "refused" / "config.json").exists()
    # asked for explicitly (studying reward shaping), it trains, and says what it trained on
    train(TrainConfig(**{**cfg.__dict__, "check_objective": False}), tmp_path / "anyway")
    written = json.loads((tmp_path / "anyway" / "objective.json").read_text())
    assert written["passed"] is False and written["reward"] == "log_cost"


def test_a_cheap_contact_lets_crashing_win_where_the_price_does_not():
    cheap = objective.check("Formation-MovingObstacle-v0", "cost", 10.0)
    assert not cheap.passed                         # driving through beats going round at 10 per step
    priced = objective.check("Formation-MovingObstacle-v0", "cost", None)
    assert priced.passed
    assert priced.collision_penalty == pytest.approx(objective.PRICE_FACTOR * priced.largest_reference_cost)


def test_a_contact_free_floor_may_tie_where_there_is_nothing_to_avoid():
    aim = objective.check("Formation-Free-v0", "cost", None)
    assert aim.contact_steps["nash"] == 0 and aim.passed
    assert aim.returns["zero"] < aim.returns[aim.reference]


def test_the_check_scores_what_the_adapter_and_simulate_score():
    # second routes: a joint learner's episode return in the SB3 adapter, and simulate's costs
    sid, seeds = "Formation-MovingObstacle-v0", (3, 4)
    for reward in objective.REWARDS:
        returns, costs, _ = objective.run_policy(sid, "nash-nsb-all", seeds, reward=reward, collision_penalty=7.0)
        env = FormationSB3VecEnv(sid, len(seeds), mode="joint", reset_seeds=list(seeds), reward=reward,
                                 collision_penalty=7.0)
        env.reset()
        policy = fe.make_policy("nash-nsb-all", env.scenario)
        got = np.zeros(len(seeds))
        for _ in range(env.scenario.n_steps):
            env.step_async(policy.act(env._ep.state()).u.reshape(len(seeds), -1) / env.scenario.u_max)
            got += env.step_wait()[1]
        np.testing.assert_allclose(got, returns, rtol=1e-5)          # the adapter's rewards are float32
    for k, s in enumerate(seeds):
        res = fe.simulate(sid, fe.make_policy("nash-nsb-all", sid), seed=s)
        assert costs[k] == pytest.approx(float(np.sum(res.player_costs)), rel=1e-9)


def test_bad_rewards_are_refused():
    with pytest.raises(fe.InvalidArgumentError, match="reward must be one of"):
        objective.check("Formation-Free-v0", "exp_cost")

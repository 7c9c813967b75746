"""The statistics of the RL pages (train.stats): rliable's IQM and stratified bootstrap, wired right."""

import numpy as np
import pytest

pytest.importorskip("rliable")
import scipy.stats  # noqa: E402

from train.stats import episode_interval, stratified_interval  # noqa: E402


def test_the_iqm_is_the_25_percent_trimmed_mean_of_every_run_episode_pair_and_its_interval_holds_it():
    from rliable import metrics

    np.random.seed(0)  # noqa: NPY002 - rliable draws its bootstrap from numpy's global generator
    scores = np.random.default_rng(1).lognormal(size=(5, 20))
    point, low, high = stratified_interval(scores, metrics.aggregate_iqm)
    assert point == pytest.approx(scipy.stats.trim_mean(scores.reshape(-1), 0.25))
    assert low < point < high


def test_a_constant_score_has_a_degenerate_interval_and_runs_are_resampled_within_episodes():
    np.random.seed(0)  # noqa: NPY002 - rliable draws its bootstrap from numpy's global generator
    flat = np.full((5, 20), 3.0)
    assert stratified_interval(flat, np.mean) == pytest.approx((3.0, 3.0, 3.0))
    # episodes differ but every run agrees within an episode: resampling runs inside each episode
    # (stratified) cannot move the mean, where resampling the pairs would
    same_runs = np.tile(np.arange(20.0), (5, 1))
    assert stratified_interval(same_runs, np.mean) == pytest.approx((9.5, 9.5, 9.5))


def test_an_episode_interval_is_the_percentile_bootstrap_of_the_mean():
    x = np.random.default_rng(3).normal(1.0, 2.0, 400)
    point, low, high = episode_interval(x)
    assert point == pytest.approx(x.mean())
    se = x.std(ddof=1) / np.sqrt(x.size)        # the normal approximation a bootstrap of 400 draws must be near
    assert low == pytest.approx(point - 1.96 * se, abs=0.25 * se)
    assert high == pytest.approx(point + 1.96 * se, abs=0.25 * se)
    assert episode_interval(np.full(10, 2.5)) == pytest.approx((2.5, 2.5, 2.5))
    with pytest.raises(ValueError, match="1-d"):
        episode_interval(np.ones((2, 3)))

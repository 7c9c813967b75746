"""The statistics of scripts/free_stats.py: rliable's IQM and stratified bootstrap, wired right."""

import numpy as np
import pytest

pytest.importorskip("rliable")
import scipy.stats  # noqa: E402


def test_the_iqm_is_the_25_percent_trimmed_mean_of_every_run_episode_pair_and_its_interval_holds_it(script):
    from rliable import metrics

    mod = script("free_stats")
    np.random.seed(0)  # noqa: NPY002 - rliable draws its bootstrap from numpy's global generator
    scores = np.random.default_rng(1).lognormal(size=(5, 20))
    point, low, high = mod._interval(scores, metrics.aggregate_iqm)
    assert point == pytest.approx(scipy.stats.trim_mean(scores.reshape(-1), 0.25))
    assert low < point < high


def test_a_constant_score_has_a_degenerate_interval_and_runs_are_resampled_within_episodes(script):
    mod = script("free_stats")
    np.random.seed(0)  # noqa: NPY002 - rliable draws its bootstrap from numpy's global generator
    flat = np.full((5, 20), 3.0)
    assert mod._interval(flat, np.mean) == pytest.approx((3.0, 3.0, 3.0))
    # episodes differ but every run agrees within an episode: resampling runs inside each episode
    # (stratified) cannot move the mean, where resampling the pairs would
    same_runs = np.tile(np.arange(20.0), (5, 1))
    assert mod._interval(same_runs, np.mean) == pytest.approx((9.5, 9.5, 9.5))

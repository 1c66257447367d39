"""The statistics behind every DQN claim: IQM and stratified bootstrap intervals, checked by hand."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from rc_testbed.dqn.report import build_results, markdown_table
from rc_testbed.dqn.scores import confidence_interval, iqm, stratified_bootstrap, summarize


def test_iqm_of_eight_values_is_the_mean_of_the_middle_four():
    # Sorted: 1 2 3 4 5 6 7 100; cut 2 from each end -> mean(3, 4, 5, 6) = 4.5.
    assert iqm([100, 1, 7, 2, 6, 3, 5, 4]) == pytest.approx(4.5)


def test_iqm_cuts_floor_of_a_quarter_from_each_end_like_scipy():
    # n = 5: int(1.25) = 1 cut each end -> mean(2, 3, 4) = 3; n = 3: nothing cut.
    assert iqm([1, 2, 3, 4, 50]) == pytest.approx(3.0)
    assert iqm([1, 2, 9]) == pytest.approx(4.0)
    scipy_stats = pytest.importorskip("scipy.stats")
    x = np.random.default_rng(3).normal(size=(7, 13))
    assert iqm(x) == pytest.approx(scipy_stats.trim_mean(x, 0.25, axis=None))


def test_iqm_ignores_a_wild_outlier_that_moves_the_mean():
    values = [10.0] * 12
    assert iqm(values + [1e6]) == pytest.approx(10.0)


def test_bootstrap_is_reproducible_with_a_seed_and_differs_across_seeds():
    m = np.random.default_rng(0).uniform(0, 50, (5, 20))
    a = stratified_bootstrap(m, reps=200, seed=7)
    assert np.array_equal(a, stratified_bootstrap(m, reps=200, seed=7))
    assert not np.array_equal(a, stratified_bootstrap(m, reps=200, seed=8))


def test_constant_scores_have_a_zero_width_interval():
    point, low, high = confidence_interval(np.full((3, 4), 7.0), reps=100)
    assert point == low == high == 7.0


def test_one_run_without_episode_resampling_has_no_spread_but_with_it_does():
    # Stratified by episode, a single run has nothing to resample; the episode level gives the interval.
    row = np.arange(20.0)
    fixed = stratified_bootstrap(row, reps=50, resample_episodes=False)
    assert np.allclose(fixed, iqm(row))
    _, low, high = confidence_interval(row, reps=500)
    assert low < iqm(row) < high


def test_stratified_resampling_keeps_each_episode_column():
    # Column j holds only the value j: with columns fixed, every resample has the same IQM.
    m = np.tile(np.arange(6.0), (4, 1))  # (4 runs, 6 episodes)
    assert np.allclose(stratified_bootstrap(m, reps=30, resample_episodes=False), iqm(m))


def test_interval_covers_the_mean_of_a_known_distribution():
    # 5 runs x 40 episodes from a normal with mean 20 (IQM of a symmetric law = its mean).
    m = np.random.default_rng(1).normal(20.0, 5.0, (5, 40))
    _, low, high = confidence_interval(m, reps=1000, seed=0)
    assert low < 20.0 < high
    assert high - low < 3.0


def test_summarize_reports_per_run_median_and_mean():
    s = summarize([[1, 2, 3], [10, 20, 60]], reps=50)
    assert s["median_per_run"] == [2.0, 20.0]
    assert s["mean_per_run"] == [2.0, 30.0]
    assert (s["runs"], s["episodes"]) == (2, 3)
    assert s["iqm_ci"][0] <= s["iqm"] <= s["iqm_ci"][1]


@pytest.mark.parametrize(
    "bad, message",
    [
        ([], "non-empty"),
        ([[1.0, np.nan]], "finite"),
        (np.zeros((2, 2, 2)), "matrix"),
    ],
)
def test_bad_score_matrices_are_refused_in_one_line(bad, message):
    with pytest.raises(ValueError, match=message):
        confidence_interval(bad, reps=10)


def test_bad_bootstrap_settings_are_refused_in_one_line():
    with pytest.raises(ValueError, match="reps"):
        stratified_bootstrap([[1.0, 2.0]], reps=0)
    with pytest.raises(ValueError, match="confidence"):
        confidence_interval([[1.0, 2.0]], confidence=1.5)
    with pytest.raises(ValueError, match="no values"):
        iqm([])


def _rows(distances):
    return {"distance_m": distances, "time_s": [d / 2 for d in distances], "status": ["crashed"] * len(distances)}


def test_results_say_which_runs_beat_the_rule_on_median_and_mean():
    rows = {
        "dqn": [_rows([30.0, 40.0, 50.0]), _rows([5.0, 10.0, 90.0])],
        "rule": [_rows([20.0, 25.0, 30.0])],
    }
    results = build_results(rows, reps=50)
    # Run 0: median 40 > 25, mean 40 > 25. Run 1: median 10 < 25 (mean 35 > 25): does not beat.
    assert results["dqn_vs_rule"]["runs_beating_rule_on_median_and_mean"] == [True, False]
    assert results["dqn_vs_rule"]["all_runs_beat_rule"] is False
    assert results["dqn_vs_rule"]["iqm_ratio"] == pytest.approx(iqm([30, 40, 50, 5, 10, 90]) / 25.0)
    table = markdown_table(results, "header")
    assert "| dqn | 2 x 3 |" in table and "1 of 2" in table


@pytest.mark.skipif(importlib.util.find_spec("rliable") is None, reason="rliable is not installed")
def test_matches_rliable_iqm_and_stratified_interval():
    from rliable import library as rly
    from rliable import metrics

    m = np.random.default_rng(2).gamma(2.0, 10.0, (5, 20))  # (runs, episodes as rliable's tasks)
    assert iqm(m) == pytest.approx(metrics.aggregate_iqm(m))
    points, intervals = rly.get_interval_estimates(
        {"dqn": m}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=4000
    )
    _, low, high = confidence_interval(m, reps=4000, resample_episodes=False)
    assert points["dqn"][0] == pytest.approx(iqm(m))
    # Different random draws: the interval ends agree to within bootstrap noise.
    assert low == pytest.approx(intervals["dqn"][0, 0], abs=0.6)
    assert high == pytest.approx(intervals["dqn"][1, 0], abs=0.6)

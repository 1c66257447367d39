"""Closed-loop deployment: exact 25 Hz, latency, the expert's Table II, a stable results schema."""

import json

import numpy as np
import pytest

from rc_testbed import suite
from rc_testbed.deploy.evaluate import RESULT_KEYS, EvalConfig, evaluate, trial_seed
from rc_testbed.deploy.loop import run_episode, timing_summary
from rc_testbed.deploy.metrics import cross_track_errors, lane_departures, lap_times
from rc_testbed.deploy.policies import CallablePolicy, load_policy
from rc_testbed.world.track import TrackConfig

PER_TRIAL_KEYS = {
    "status",
    "success",
    "overtake_success",
    "collision",
    "off_track",
    "top_speed_kmh",
    "lane_departures",
    "mean_abs_cross_track_m",
    "laps",
    "lap_times_s",
    "duration_s",
    "seed",
}


def test_loop_runs_at_exactly_25_hz_of_sim_time():
    calls = []

    def policy(observation, physics):
        calls.append(physics.data.time)
        return 0.0, 0.3

    env = suite.load("track", "lane_keep", task_kwargs={"random": 0, "time_limit_s": 2.0})
    trace = run_episode(env, CallablePolicy(policy, needs_pixels=False))
    np.testing.assert_allclose(np.diff(calls), 0.04, atol=1e-9)
    assert len(calls) == 50
    assert timing_summary([trace])["control_rate_sim_hz"] == pytest.approx(25.0)


def test_metric_functions_against_hand_counts():
    track = TrackConfig()
    edge = track.half_width_m - 0.15
    lateral = [0.45, 0.45, edge + 0.01, edge + 0.02, 0.45, -edge - 0.05, -0.45]
    assert lane_departures(track, lateral) == 2
    np.testing.assert_allclose(cross_track_errors(track, [0.45, 0.0, -0.5]), [0.0, 0.45, 0.05])
    L = track.length_m
    times = np.arange(0, 30, 0.04)
    assert lap_times(track, times, times * L / 10.0)[:2] == pytest.approx([10.0, 10.0], abs=0.05)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["overtake_straight", "overtake_corner"])
def test_expert_scores_a_full_table_ii(task, tmp_path):
    config = EvalConfig(task=task, trials=20, video_trial=None)
    results = evaluate("expert", config, tmp_path, progress=False)
    assert results["trials"] == 20
    assert results["successful_overtakes"] == 20 and results["collisions"] == 0
    assert results["top_speed_kmh"] >= 21.0
    assert results["lane_departures"] == 0
    # Held out: every trial seed is above every collection seed.
    assert all(row["seed"] >= 1_000_000 for row in results["per_trial"])
    assert (tmp_path / "trajectories.png").stat().st_size > 10_000


def test_results_schema_is_stable(tmp_path):
    config = EvalConfig(task="overtake_straight", trials=2, video_trial=None)
    evaluate("expert", config, tmp_path, progress=False)
    results = json.loads((tmp_path / "results.json").read_text())
    assert tuple(results) == RESULT_KEYS
    for row in results["per_trial"]:
        assert set(row) == PER_TRIAL_KEYS
    assert set(results["timing"]) == {
        "control_rate_sim_hz",
        "control_rate_wall_hz",
        "real_time_factor",
        "policy_latency_ms",
        "loop_latency_ms",
    }
    assert "| overtake_straight | expert | 2/2 |" in (tmp_path / "table.md").read_text()


def test_trial_seeds_are_disjoint_from_collection_and_policy_errors_are_clear(tmp_path):
    assert trial_seed(0, 0) == 1_000_000 and trial_seed(3, 7) == 1_003_007
    with pytest.raises(FileNotFoundError, match="neither 'expert' nor an existing checkpoint"):
        load_policy(str(tmp_path / "missing.pt"))


@pytest.mark.render
@pytest.mark.slow
def test_evaluation_video_shows_fisheye_beside_chase(tmp_path):
    import imageio.v2 as imageio

    config = EvalConfig(task="overtake_straight", trials=1, trial_seconds=2.0, video_trial=0)
    results = evaluate("expert", config, tmp_path, progress=False)
    video = tmp_path / results["per_trial"][0]["video"]
    frames = imageio.mimread(video)
    assert len(frames) == 51 and frames[0].shape == (240, 560, 3)


@pytest.mark.slow
def test_trials_in_worker_processes_score_exactly_as_in_one(tmp_path):
    config = EvalConfig(task="overtake_corner", trials=4, trial_seconds=4.0, video_trial=None)
    one = evaluate("expert", config, tmp_path / "one", progress=False)
    two = evaluate("expert", EvalConfig(**{**config.to_dict(), "workers": 2}), tmp_path / "two", progress=False)
    assert two["per_trial"] == one["per_trial"]  # same seeds, same order, same scores
    assert two["policy"] == one["policy"] == "expert"
    assert two["config"]["workers"] == 2


@pytest.mark.slow
def test_a_set_of_evaluations_run_together_scores_each_as_alone(tmp_path):
    """evaluate_many (the robustness matrix's path) pools every run's trials yet writes each run as evaluate() would."""
    from rc_testbed.backends import Backend
    from rc_testbed.deploy.evaluate import EvalRun, evaluate_many
    from rc_testbed.paths import SHIPPED_POLICY

    configs = [
        # Worker processes on both sides: a network's CPU arithmetic depends on torch's thread count.
        EvalConfig(task="overtake_corner", trials=2, trial_seconds=2.0, video_trial=None, workers=2),
        EvalConfig(task="lane_keep", trials=3, trial_seconds=2.0, video_trial=None, latency_ms=60.0, workers=2),
    ]
    specs = ["expert", str(SHIPPED_POLICY)]
    alone = [evaluate(s, c, tmp_path / f"alone_{i}", progress=False) for i, (s, c) in enumerate(zip(specs, configs))]
    finished = []
    runs = [EvalRun(s, c, tmp_path / f"set_{i}") for i, (s, c) in enumerate(zip(specs, configs))]
    together = evaluate_many(runs, False, Backend(workers=2), on_finished=lambda i, _: finished.append(i))
    assert sorted(finished) == [0, 1]
    for i, (one, pooled) in enumerate(zip(alone, together)):
        assert pooled["per_trial"] == one["per_trial"] and pooled["policy"] == one["policy"]
        assert json.loads((tmp_path / f"set_{i}" / "results.json").read_text())["per_trial"] == one["per_trial"]
        assert (tmp_path / f"set_{i}" / "trajectories.png").exists()

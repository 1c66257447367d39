"""The overtaking scenarios start where they say, and end as a crash or an overtake."""

import numpy as np
import pytest

from rc_testbed import suite
from rc_testbed.drivers.overtake import OvertakeDriver
from rc_testbed.world.track import corner_midpoints, in_lane, progress_delta, segment_kind, straight_midpoints

CASES = [("overtake_straight", "straight"), ("overtake_corner", "corner"), ("overtake_corner_moving", "corner")]


@pytest.mark.parametrize("task,kind", CASES)
def test_leader_starts_ahead_in_the_egos_lane_at_the_scenario_location(task, kind):
    env = suite.load("track", task, task_kwargs={"random": 0})
    env.reset()
    ego, leader = env.physics.car_states()
    track = env.physics.track
    config = env.task.config
    gap = progress_delta(track, ego.s_m, leader.s_m)
    assert config.initial_gap_m - config.gap_jitter_m <= gap <= config.initial_gap_m + config.gap_jitter_m
    for state in (ego, leader):
        assert in_lane(track, state.lateral_m, env.task.ego_lane, 0.1)
    if config.speed_ratio == 0.0:
        target = {**straight_midpoints(track), **corner_midpoints(track)}[config.location]
        assert abs(progress_delta(track, target, leader.s_m)) < 1e-6
        assert segment_kind(track, leader.s_m) == kind
        assert leader.speed_mps == 0.0
    else:
        assert leader.speed_mps == pytest.approx(config.speed_ratio * config.reference_speed_mps)


@pytest.mark.parametrize("task", ["overtake_straight", "overtake_corner"])
def test_driving_straight_into_the_leader_is_a_crash(task):
    env = suite.load("track", task, task_kwargs={"random": 0})
    timestep = env.reset()
    while not timestep.last():
        # Lane keeping without passing: follow the lane centre at speed.
        state = env.physics.car_state(0)
        steer = np.clip(
            -3.0 * (state.lateral_m - (-0.45 if env.task.ego_lane else 0.45)) - 2.0 * state.heading_error_rad, -1, 1
        )
        timestep = env.step([steer, 0.6])
    assert env.task.status == "crashed"
    assert timestep.discount == 0.0


@pytest.mark.parametrize(
    "task", ["overtake_straight", "overtake_corner", "overtake_straight_moving", "overtake_corner_outside"]
)
def test_a_scripted_pass_ends_as_an_overtake(task):
    env = suite.load("track", task, task_kwargs={"random": 1})
    timestep = env.reset()
    driver = OvertakeDriver(env.physics.track, env.task.ego_lane)
    driver.reset(np.random.default_rng(0))
    while not timestep.last():
        ego, *others = env.physics.car_states()
        out = driver.act(ego, others, env.physics.data.time)
        timestep = env.step([out.steering, out.throttle])
    assert env.task.status == "overtake_complete"
    assert env.task.min_gap_m > 0.5


def test_lane_keep_counts_laps_and_ends_when_asked():
    env = suite.load("track", "lane_keep", task_kwargs={"random": 0, "laps": 1, "start_speed_mps": 3.0})
    from rc_testbed.drivers.lane_keeper import LaneKeeper

    driver = LaneKeeper(env.physics.track, env.task.ego_lane)
    driver.reset(np.random.default_rng(0))
    timestep = env.reset()
    steps = 0
    while not timestep.last():
        out = driver.act(env.physics.car_state(0), [], env.physics.data.time)
        timestep = env.step([out.steering, out.throttle])
        steps += 1
    assert env.task.status == "lap_complete"
    assert env.task.progress_m[0] == pytest.approx(env.physics.track.length_m, abs=0.3)
    assert steps * 0.04 < 20.0

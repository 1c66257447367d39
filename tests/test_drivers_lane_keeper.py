"""The lane keeper and the leader on real physics: laps in lane, speed on straights, grip in corners."""

import numpy as np
import pytest
from drivers_harness import run

from rc_testbed.drivers.lane_keeper import LaneKeeper
from rc_testbed.drivers.leader import Leader, Stationary
from rc_testbed.world.fleet import CAR_HALF_WIDTH_M
from rc_testbed.world.track import (
    LANE_INNER,
    LANE_OUTER,
    TrackConfig,
    in_lane,
    lane_center_offset,
    progress_delta,
    segment_kind,
)

TRACK = TrackConfig()
GRIP_MPS2 = 9.0  # tyre friction 1.0 on a flat floor


def _lap(driver, car, lane, duration_s=16.0, speed_mps=0.0):
    drivers = [None, None]
    drivers[car] = driver
    starts = [None, None]
    starts[car] = (0.0, lane_center_offset(TRACK, lane), speed_mps)
    log = run(drivers, starts, duration_s)
    s, d, v = log.series(car, "s_m"), log.series(car, "lateral_m"), log.series(car, "speed_mps")
    progress = np.concatenate([[0.0], np.cumsum(progress_delta(TRACK, s[:-1], s[1:]))])
    return log, s, d, v, progress


@pytest.mark.parametrize("car", [0, 1])
@pytest.mark.parametrize("lane", [LANE_INNER, LANE_OUTER])
def test_lane_keeper_laps_in_lane(car, lane):
    log, s, d, v, progress = _lap(LaneKeeper(TRACK, lane), car, lane)
    done = np.flatnonzero(progress >= TRACK.length_m)
    assert done.size, f"no lap in 16 s: covered {progress[-1]:.1f} of {TRACK.length_m:.1f} m"
    lap_ticks = done[0]
    lap = slice(0, lap_ticks + 1)
    # The whole footprint stays inside the lane for the whole lap.
    assert in_lane(TRACK, d[lap], lane, CAR_HALF_WIDTH_M).all(), np.max(np.abs(d - lane_center_offset(TRACK, lane)))
    straight = segment_kind(TRACK, s[lap]) == "straight"
    corner = ~straight
    a_lat = np.abs(v * log.series(car, "yaw_rate_rad_s"))[lap]
    assert v[lap][straight].max() >= 5.5
    assert a_lat[corner].max() < 0.9 * GRIP_MPS2
    assert np.abs(log.series(car, "heading_error_rad")[lap]).max() < 0.2  # no slide
    out = log.outputs
    assert all(o[car].gate and o[car].mode == "lap" for o in out)
    print(
        f"\nlane keeper car{car} lane{lane}: lap {lap_ticks * 0.04:.2f} s, top {v[lap].max():.2f} m/s, "
        f"corner min {v[lap][corner].min():.2f} m/s, max |e| "
        f"{np.abs(d[lap] - lane_center_offset(TRACK, lane)).max():.3f} m, max a_lat {a_lat.max():.2f} m/s^2"
    )


def test_leader_drives_at_its_fraction_and_stationary_stays_put():
    leader = Leader(TRACK, LANE_OUTER, speed_fraction=0.6, reference_speed_mps=6.0)
    log = run([leader, Stationary()], [(0.0, -0.45, 3.6), (20.0, 0.45, 0.0)], 6.0)
    v0, s1 = log.series(0, "speed_mps"), log.series(1, "s_m")
    straight = segment_kind(TRACK, log.series(0, "s_m")) == "straight"
    assert 0.55 * 6.0 < np.median(v0[straight]) < 0.65 * 6.0
    assert in_lane(TRACK, log.series(0, "lateral_m"), LANE_OUTER, CAR_HALF_WIDTH_M).all()
    assert np.ptp(s1) < 0.02 and np.abs(log.series(1, "speed_mps")).max() < 0.05
    assert not any(o[1].gate for o in log.outputs) and log.outputs[0][1].mode == "stationary"


def test_lane_keeper_is_a_pure_function_of_state():
    keeper = LaneKeeper(TRACK, LANE_INNER)
    log = run([keeper, None], [(10.0, 0.5, 4.0), None], 1.0)
    for row, out in zip(log.states, log.outputs):
        again = keeper.act(row[0], [], 0.0)
        assert again == out[0]

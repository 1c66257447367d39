"""Recovery injection on real physics: the gate records exactly the return-to-lane frames."""

import numpy as np
import pytest
from drivers_harness import run

from rc_testbed.drivers.lane_keeper import LaneKeeper, LaneKeeperConfig
from rc_testbed.drivers.recovery import LARGE, SMALL, OscillatingRecovery, RecoveryConfig
from rc_testbed.world.track import LANE_INNER, LANE_OUTER, TrackConfig, lane_center_offset, on_track

TRACK = TrackConfig()


def _drive(lane, seed, duration_s=30.0):
    driver = OscillatingRecovery(LaneKeeper(TRACK, lane, LaneKeeperConfig(cruise_speed_mps=4.5)))
    log = run([driver, None], [(0.0, lane_center_offset(TRACK, lane), 3.0), None], duration_s, seed=seed)
    return driver, log


@pytest.mark.parametrize("lane", [LANE_INNER, LANE_OUTER])
def test_gate_is_exactly_the_return_to_lane_frames(lane):
    driver, log = _drive(lane, seed=lane)
    config = driver.config
    e = log.series(0, "lateral_m") - lane_center_offset(TRACK, lane)
    gate, phase = log.out(0, "gate"), log.out(0, "phase")
    steering, throttle = log.out(0, "steering"), log.out(0, "throttle")
    label_s, label_t = log.out(0, "label_steering"), log.out(0, "label_throttle")
    # The rule, re-derived frame by frame from the logged offsets.
    expected = np.zeros_like(gate)
    expected[1:] = (phase[1:] == "return") & (np.abs(e[1:]) > config.min_gate_offset_m) & (e[1:] * (e[1:] - e[:-1]) < 0)
    np.testing.assert_array_equal(gate, expected)
    assert gate.any()
    # Never recorded while leaving: |e| did not grow since the previous frame, and never in a swerve.
    assert (np.abs(e[1:][gate[1:]]) < np.abs(e[:-1][gate[1:]])).all()
    assert not gate[phase == "swerve_out"].any() and not gate[phase == "drive"].any()
    # The swerves are real departures: the car does leave the lane beyond the footprint.
    assert np.abs(e).max() > 0.5
    # Recorded frames execute the expert's clean command; labels stay in range.
    np.testing.assert_array_equal(steering[gate], label_s[gate])
    np.testing.assert_array_equal(throttle[gate], label_t[gate])
    returning = phase == "return"
    np.testing.assert_array_equal(steering[returning], label_s[returning])
    for values in (steering, throttle, label_s, label_t):
        assert np.all(np.abs(values) <= 1.0)
    # The swerve steering differs from the label (the car is steered away, not driven by the expert).
    assert np.abs(steering - label_s)[phase == "swerve_out"].max() > 0.1
    # Both oscillation sizes occur and each swerve reaches about its amplitude.
    sizes = {w.size for w in driver.swerves}
    assert sizes == {SMALL, LARGE}
    assert all(config.small_offset_m[0] <= w.amplitude_m <= config.large_offset_m[1] for w in driver.swerves)
    assert on_track(TRACK, log.series(0, "lateral_m")).all()
    assert np.all(log.out(0, "mode") == "recovery")
    print(
        f"\nrecovery lane{lane}: gated {gate.mean():.3f} of {gate.size} frames, "
        f"{sum(w.size == SMALL for w in driver.swerves)} small / {sum(w.size == LARGE for w in driver.swerves)} "
        f"large swerves, max |e| {np.abs(e).max():.2f} m"
    )


def test_recovery_is_seeded_by_reset_only():
    a, log_a = _drive(LANE_INNER, seed=7, duration_s=8.0)
    b, log_b = _drive(LANE_INNER, seed=7, duration_s=8.0)
    c, _ = _drive(LANE_INNER, seed=8, duration_s=8.0)
    assert log_a.outputs == log_b.outputs and a.swerves == b.swerves
    assert a.swerves != c.swerves


def test_config_validation():
    with pytest.raises(ValueError, match="small_offset_m"):
        RecoveryConfig(small_offset_m=(0.4, 0.2))

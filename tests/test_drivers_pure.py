"""Pure pieces of the drivers against analytic or brute-force references."""

import numpy as np
import pytest

from rc_testbed.drivers import pure_pursuit as pp
from rc_testbed.drivers.base import DriverOutput
from rc_testbed.drivers.lane_keeper import throttle_command
from rc_testbed.drivers.overtake import bumper_gap_m, stopping_speed_mps
from rc_testbed.drivers.recovery import recovery_gate
from rc_testbed.drivers.reference import LaneChange, change_length_m, cosine_blend
from rc_testbed.drivers.speed_profile import SpeedProfileConfig, corner_speed, target_speed
from rc_testbed.world.fleet import CAR_HALF_LENGTH_M, CarState
from rc_testbed.world.track import TrackConfig, centerline, corner_entries, lane_center_offset

TRACK = TrackConfig()


@pytest.mark.parametrize("radius", [0.8, 2.55, -3.45, 20.0])
@pytest.mark.parametrize("angle", [0.1, 0.5, 1.2])
def test_pursuit_curvature_is_the_tangent_circle_through_the_goal(radius, angle):
    # A point on the circle of signed radius R tangent to +x at the origin.
    gx, gy = abs(radius) * np.sin(angle), radius * (1 - np.cos(angle))
    assert pp.pursuit_curvature(gx, gy) == pytest.approx(1.0 / radius)


def test_pursuit_straight_ahead_and_degenerate_goal():
    assert pp.pursuit_curvature(2.0, 0.0) == 0.0
    assert pp.pursuit_curvature(0.0, 0.0) == 0.0


def test_curvature_to_steering_is_bicycle_angle_over_full_lock():
    assert pp.curvature_to_steering(1 / 2.0, 0.33, 0.38) == pytest.approx(np.arctan(0.33 / 2.0) / 0.38)
    assert pp.curvature_to_steering(-100.0, 0.33, 0.38) == -1.0


def test_lookahead_grows_with_speed_and_is_clipped():
    assert pp.lookahead_distance(4.0, 0.4, 0.25, 0.6, 2.4) == pytest.approx(1.4)
    assert pp.lookahead_distance(0.0, 0.4, 0.25, 0.6, 2.4) == pytest.approx(0.6)
    assert pp.lookahead_distance(-20.0, 0.4, 0.25, 0.6, 2.4) == pytest.approx(2.4)


def test_car_frame_and_rear_axle():
    yaw = 0.5 * np.pi
    assert pp.rear_axle(1.0, 2.0, yaw, 0.165) == pytest.approx((1.0, 2.0 - 0.165))
    # A point 1 m north of a car facing north is 1 m straight ahead; 1 m west is 1 m to its left.
    assert pp.to_car_frame(1.0, 3.0, 1.0, 2.0, yaw) == pytest.approx((1.0, 0.0))
    assert pp.to_car_frame(0.0, 2.0, 1.0, 2.0, yaw) == pytest.approx((0.0, 1.0))


def _brute_force_profile(track, d, config, ds=0.005):
    """The classic pass: grip limit per point, then backward (braking) and forward (accelerating) sweeps."""
    s = np.arange(0.0, track.length_m, ds)
    _, _, _, k = centerline(track, s, d)
    v = np.minimum(config.cruise_speed_mps, np.sqrt(config.a_lat_max_mps2 / np.maximum(k, 1e-9)))
    n = len(s)
    for _ in range(2):  # twice round, so the lap wrap-around is settled
        for i in range(2 * n - 1, -1, -1):
            v[i % n] = min(v[i % n], np.sqrt(v[(i + 1) % n] ** 2 + 2 * config.decel_mps2 * ds))
        for i in range(2 * n):
            v[i % n] = min(v[i % n], np.sqrt(v[(i - 1) % n] ** 2 + 2 * config.accel_mps2 * ds))
    return s, v


@pytest.mark.parametrize("lane", [0, 1])
def test_speed_profile_matches_forward_backward_pass(lane):
    config = SpeedProfileConfig()
    d = lane_center_offset(TRACK, lane)
    s, v_ref = _brute_force_profile(TRACK, d, config)
    v = target_speed(TRACK, s, d, config)
    assert np.max(np.abs(v - v_ref)) < 0.02


def test_speed_profile_analytic_values():
    config = SpeedProfileConfig(cruise_speed_mps=6.0, a_lat_max_mps2=6.5, decel_mps2=4.0, accel_mps2=5.0)
    d = lane_center_offset(TRACK, 0)
    v_c = np.sqrt(6.5 * (TRACK.corner_radius_m - d))
    assert corner_speed(TRACK, d, 6.5) == pytest.approx(v_c)
    entry = corner_entries(TRACK)[0]
    assert target_speed(TRACK, entry + 1.0, d, config) == pytest.approx(v_c)  # in the corner
    assert target_speed(TRACK, entry - 1.0, d, config) == pytest.approx(np.sqrt(v_c**2 + 2 * 4.0 * 1.0))
    exit_ = entry + 0.5 * np.pi * TRACK.corner_radius_m
    assert target_speed(TRACK, exit_ + 1.0, d, config) == pytest.approx(np.sqrt(v_c**2 + 2 * 5.0 * 1.0))
    assert target_speed(TRACK, 0.0, d, config) == pytest.approx(6.0)  # middle of the long straight
    # The inner lane is tighter, so slower in corners.
    assert target_speed(TRACK, entry + 1.0, 0.45, config) < target_speed(TRACK, entry + 1.0, -0.45, config)


@pytest.mark.parametrize("track", [TRACK, TrackConfig(straight_x_m=9.0, straight_y_m=3.0, corner_radius_m=1.2)])
def test_one_point_speed_in_floats_equals_the_array_version_bit_for_bit(track):
    """The drivers' float path (one point a step) against the vectorised formulas, seams and corners included."""
    rng = np.random.default_rng(0)
    config = SpeedProfileConfig(cruise_speed_mps=5.5, a_lat_max_mps2=6.0, decel_mps2=3.5, accel_mps2=4.5)
    entries = corner_entries(track)
    corner = 0.5 * np.pi * track.corner_radius_m
    s_values = [
        *rng.uniform(-track.length_m, 2 * track.length_m, 300),
        0.0,
        track.length_m,
        *entries,
        *(entries + corner),
    ]
    for s in s_values:
        for d in (-0.45, 0.0, 0.45, float(rng.uniform(-2, 2))):
            fast = target_speed(track, float(s), float(d), config)
            assert type(fast) is float
            assert fast == float(target_speed(track, np.array(s), np.array(d), config)), (s, d)


def test_cosine_lane_change():
    assert cosine_blend([-1.0, 0.0, 0.5, 1.0, 2.0]) == pytest.approx([0.0, 0.0, 0.5, 1.0, 1.0])
    change = LaneChange(start_s_m=TRACK.length_m - 1.0, length_m=4.0, from_m=0.45, to_m=-0.45)
    # Wrap-safe: the change starts 1 m before the lap line and is half done 1 m after it.
    assert change.offset(TRACK, 1.0) == pytest.approx(0.0, abs=1e-12)
    assert change.offset(TRACK, 5.0) == pytest.approx(-0.45)
    assert change.offset(TRACK, TRACK.length_m - 3.0) == pytest.approx(0.45)
    assert change_length_m(6.0, 1.1, 3.0) == pytest.approx(6.6)
    assert change_length_m(1.0, 1.1, 3.0) == pytest.approx(3.0)


def test_throttle_feedforward_and_feedback():
    assert throttle_command(3.4, 3.4, 6.8, 0.3) == pytest.approx(0.5)
    assert throttle_command(3.4, 2.4, 6.8, 0.3) == pytest.approx(0.8)
    assert throttle_command(0.0, 6.0, 6.8, 0.3) == -1.0


def _state(s, d=0.0, v=0.0, index=0):
    return CarState(index, 0.0, 0.0, 0.0, v, 0.0, s, d, 0.0, 0.0)


def test_bumper_gap_and_stopping_speed():
    assert bumper_gap_m(TRACK, _state(TRACK.length_m - 1.0), _state(2.0)) == pytest.approx(3.0 - 2 * CAR_HALF_LENGTH_M)
    assert stopping_speed_mps(4.4, 0.0, 4.0, 0.4) == pytest.approx(np.sqrt(2 * 4.0 * 4.0))
    assert stopping_speed_mps(0.1, 2.0, 4.0, 0.4) == pytest.approx(2.0)


@pytest.mark.parametrize(
    "phase, e, e_prev, expected",
    [
        ("return", 0.30, 0.40, True),  # shrinking from the left
        ("return", -0.30, -0.40, True),  # shrinking from the right
        ("return", 0.40, 0.30, False),  # growing
        ("return", 0.20, -0.10, False),  # overshoot through the centre, growing on the other side
        ("return", -0.04, 0.10, False),  # crossed the centre
        ("return", 0.04, 0.06, False),  # within the dead band: lane keeping
        ("return", 0.30, None, False),  # no rate yet
        ("swerve_out", 0.30, 0.40, False),
        ("drive", 0.30, 0.40, False),
    ],
)
def test_recovery_gate_truth_table(phase, e, e_prev, expected):
    assert recovery_gate(phase, e, e_prev, 0.05) is expected


def test_driver_output_validates():
    DriverOutput(0.0, 1.0, -1.0, 0.5, True, "lap", "lane_keep")
    with pytest.raises(ValueError, match="throttle"):
        DriverOutput(0.0, 1.5, 0.0, 0.0, True, "lap", "x")
    with pytest.raises(ValueError, match="label_steering"):
        DriverOutput(0.0, 0.0, float("nan"), 0.0, True, "lap", "x")
    with pytest.raises(ValueError, match="mode"):
        DriverOutput(0.0, 0.0, 0.0, 0.0, True, "race", "x")


def test_demonstration_noise_keeps_the_experts_mode_gate_and_clean_label():
    from rc_testbed.drivers.dart import DART

    class Fixed:
        def reset(self, rng):
            pass

        def act(self, ego, others=(), time_s=0.0):
            return DriverOutput(0.2, 0.5, 0.2, 0.5, False, "overtake", "pass")

    noisy = DART(Fixed(), 0.1, 0.05, keep_mode=True)
    noisy.reset(np.random.default_rng(0))
    outs = [noisy.act(None) for _ in range(200)]
    assert all(o.mode == "overtake" and o.gate is False and o.label_steering == 0.2 for o in outs)
    executed = np.array([o.steering for o in outs])
    assert executed.std() == pytest.approx(0.1, rel=0.2) and abs(executed.mean() - 0.2) < 0.03
    # Without keep_mode it is a DART session: every frame a 'dart' label.
    plain = DART(Fixed(), 0.1, 0.05)
    plain.reset(np.random.default_rng(0))
    assert plain.act(None).mode == "dart" and plain.act(None).gate is True

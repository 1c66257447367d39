"""Track geometry against brute-force references."""

import numpy as np
import pytest

from rc_testbed.world import track as T

TRACKS = [T.TrackConfig(), T.TrackConfig(straight_x_m=5.0, straight_y_m=0.0, corner_radius_m=2.0, lane_width_m=0.7)]


def dense_centerline(track, n=200_000):
    s = np.linspace(0.0, track.length_m, n, endpoint=False)
    x, y, heading, _ = T.centerline(track, s)
    return s, x, y, heading


@pytest.mark.parametrize("track", TRACKS)
def test_centerline_is_continuous_and_unit_speed(track):
    s, x, y, heading = dense_centerline(track)
    step = np.hypot(np.diff(x, append=x[:1]), np.diff(y, append=y[:1]))
    np.testing.assert_allclose(step, track.length_m / len(s), rtol=1e-3)
    # Heading is the direction of travel.
    direction = np.arctan2(np.diff(y), np.diff(x))
    assert np.abs(T.wrap_angle(direction - heading[:-1])).max() < 1e-3


@pytest.mark.parametrize("track", TRACKS)
def test_project_matches_brute_force_nearest_point(track):
    s_ref, x_ref, y_ref, _ = dense_centerline(track, 40_000)
    rng = np.random.default_rng(0)
    s0 = rng.uniform(0, track.length_m, 500)
    d0 = rng.uniform(-1.5 * track.half_width_m, 1.5 * track.half_width_m, 500)
    x, y, _, _ = T.centerline(track, s0, d0)
    s, d = T.project(track, x, y)
    dist = np.hypot(x[:, None] - x_ref[None], y[:, None] - y_ref[None])
    nearest = dist.argmin(axis=1)
    spacing = track.length_m / len(s_ref)
    assert np.abs(T.progress_delta(track, s_ref[nearest], s)).max() < 2 * spacing
    np.testing.assert_allclose(np.abs(d), dist.min(axis=1), atol=1e-3)
    # Round trip: the offsets we placed the points at come back.
    np.testing.assert_allclose(d, d0, atol=1e-9)
    assert np.abs(T.progress_delta(track, s0, s)).max() < 1e-9


def test_lateral_offset_is_positive_towards_the_infield():
    track = T.TrackConfig()
    _, d_in = T.project(track, 0.0, -track.straight_y_m / 2 - track.corner_radius_m + 0.3)
    _, d_out = T.project(track, 0.0, -track.straight_y_m / 2 - track.corner_radius_m - 0.3)
    assert d_in > 0 > d_out


def test_progress_delta_is_signed_across_the_lap_wrap():
    track = T.TrackConfig()
    L = track.length_m
    assert T.progress_delta(track, L - 0.2, 0.3) == pytest.approx(0.5)
    assert T.progress_delta(track, 0.3, L - 0.2) == pytest.approx(-0.5)
    assert T.progress_delta(track, 10.0, 10.4) == pytest.approx(0.4)
    # Summed over a dense lap driven forwards, progress is exactly one lap.
    s = np.linspace(0, 3 * L, 10_001) % L
    assert np.sum(T.progress_delta(track, s[:-1], s[1:])) == pytest.approx(3 * L)
    # Driving backwards is negative, never a reward for wrapping.
    assert np.sum(T.progress_delta(track, s[1:][::-1], s[:-1][::-1])) == pytest.approx(-3 * L)


def test_curvature_and_lane_offsets():
    track = T.TrackConfig()
    apex = T.corner_midpoints(track)["top_right"]
    _, _, _, k_inner = T.centerline(track, apex, T.lane_center_offset(track, T.LANE_INNER))
    _, _, _, k_outer = T.centerline(track, apex, T.lane_center_offset(track, T.LANE_OUTER))
    assert k_inner == pytest.approx(1 / (track.corner_radius_m - track.lane_width_m / 2))
    assert k_outer == pytest.approx(1 / (track.corner_radius_m + track.lane_width_m / 2))
    for name, s in T.straight_midpoints(track).items():
        assert T.segment_kind(track, s) == "straight", name
    with pytest.raises(ValueError, match="lane"):
        T.lane_center_offset(track, 2)


def test_heading_error_and_lane_membership():
    track = T.TrackConfig()
    x, y, heading, _ = T.centerline(track, 20.0, 0.45)
    s, d, err, _ = T.track_coordinates(track, x, y, heading + 0.2)
    assert err == pytest.approx(0.2)
    assert T.in_lane(track, d, T.LANE_INNER, 0.15) and not T.in_lane(track, d, T.LANE_OUTER)
    assert T.on_track(track, 0.9) and not T.on_track(track, 1.2, 0.15)
    assert T.gap_ahead(track, track.length_m - 1.0, 2.0) == pytest.approx(3.0)


def test_config_validation():
    with pytest.raises(ValueError, match="corner_radius_m"):
        T.TrackConfig(corner_radius_m=0.5, lane_width_m=0.9)

"""The per-step float path of track coordinates gives what the array functions give."""

import numpy as np
import pytest

from rc_testbed.world.track import TrackConfig, centerline, track_coordinates
from rc_testbed.world.track_point import pose_coordinates, wrap

TRACKS = [
    TrackConfig(),
    TrackConfig(straight_x_m=0.0, straight_y_m=3.0, corner_radius_m=2.0),
    TrackConfig(straight_x_m=10.0, straight_y_m=0.0, lane_width_m=1.2, corner_radius_m=4.0),
]


def _poses(track: TrackConfig, rng: np.random.Generator) -> list[tuple[float, float, float]]:
    poses = [tuple(p) for p in rng.uniform(-16, 16, (2000, 3))]
    # On and beside the centre line at every piece boundary and in between: the ties and seams.
    for s in np.linspace(0.0, track.length_m, 181):
        for d in (-0.6, 0.0, 0.45):
            x, y, heading, _ = centerline(track, s, d)
            poses.append((float(x), float(y), float(heading) + 0.2))
    return poses


@pytest.mark.parametrize("track", TRACKS)
def test_pose_coordinates_equal_the_array_version_everywhere(track):
    rng = np.random.default_rng(1)
    for x, y, yaw in _poses(track, rng):
        expected = [float(v) for v in track_coordinates(track, x, y, yaw)]
        got = pose_coordinates(track, x, y, yaw)
        ds = abs(got[0] - expected[0])
        assert min(ds, track.length_m - ds) < 1e-9  # s may wrap at the lap's start
        assert got[1:] == pytest.approx(expected[1:], abs=1e-9)
        assert all(isinstance(v, float) for v in got)


def test_wrap_matches_the_array_wrap():
    from rc_testbed.world.track import wrap_angle

    for angle in np.linspace(-20, 20, 4001):
        assert wrap(float(angle)) == pytest.approx(float(wrap_angle(angle)), abs=1e-12)
    assert wrap(np.pi) == pytest.approx(np.pi) and wrap(-np.pi) == pytest.approx(np.pi)


@pytest.mark.parametrize("track", TRACKS)
def test_project_and_centerline_points_equal_the_array_versions(track):
    from rc_testbed.world.track import project
    from rc_testbed.world.track_point import centerline_point, project_point

    rng = np.random.default_rng(2)
    for x, y, _ in _poses(track, rng):
        s, d = (float(v) for v in project(track, x, y))
        got_s, got_d = project_point(track, x, y)
        assert min(abs(got_s - s), track.length_m - abs(got_s - s)) < 1e-9 and got_d == pytest.approx(d, abs=1e-9)
    for s in np.concatenate([rng.uniform(-5, 2 * track.length_m, 500), np.linspace(0, track.length_m, 97)]):
        for d in (-0.4, 0.0, 0.3):
            expected = [float(v) for v in centerline(track, s, d)]
            assert centerline_point(track, float(s), d) == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("track", TRACKS)
def test_projecting_onto_the_candidate_pieces_equals_projecting_onto_all_nine_bit_for_bit(track):
    from rc_testbed.world.track_point import _nearest, _pieces, project_point

    rng = np.random.default_rng(3)
    a, b = track.straight_x_m / 2, track.straight_y_m / 2
    points = [(x, y) for x, y, _ in _poses(track, rng)]
    # On and a hair beside every border of the candidate regions, near and far away: the ties.
    for edge_x in (-a, 0.0, a):
        for offset in (0.0, 1e-12, -1e-12, 1e-7, -1e-7, 1e-3, -1e-3):
            points += [(edge_x + offset, y) for y in np.linspace(-60, 60, 41)]
    for edge_y in (-b, b):
        for offset in (0.0, 1e-12, -1e-12, 1e-7, -1e-7, 1e-3, -1e-3):
            points += [(x, edge_y + offset) for x in np.linspace(-60, 60, 41)]
    points += [tuple(p) for p in rng.uniform(-400, 400, (2000, 2))]
    for x, y in points:
        x, y = float(x), float(y)
        s, d = _nearest(_pieces(track), track.corner_radius_m, x, y)
        assert project_point(track, x, y) == (s % track.length_m, d), (x, y)


def test_one_cars_progress_and_lane_tests_in_floats_equal_the_array_versions_bit_for_bit():
    from rc_testbed.world.track import LANES, in_lane, on_track, progress_delta, progress_delta_m

    track = TRACKS[0]
    rng = np.random.default_rng(4)
    s_prev, s_now = rng.uniform(0, track.length_m, (2, 3000))
    s_now[:20] = s_prev[:20]  # no move
    s_now[20:40] = (s_prev[20:40] + 0.5 * track.length_m) % track.length_m  # half a lap
    expected = progress_delta(track, s_prev, s_now)
    got = [progress_delta_m(track, float(p), float(n)) for p, n in zip(s_prev, s_now)]
    np.testing.assert_array_equal(got, expected)
    for d in rng.uniform(-2, 2, 2000).tolist() + [0.45, -0.45, 0.9, -0.9, 1.05]:
        assert on_track(track, d, 0.15) == bool(on_track(track, np.array(d), 0.15))
        assert isinstance(on_track(track, d), bool)
        for lane in LANES:
            assert in_lane(track, d, lane, 0.15) == bool(in_lane(track, np.array([d]), lane, 0.15)[0])

"""Tracks as data: layouts against analytic and brute-force references, and every job on them."""

import json

import numpy as np
import pytest

from rc_testbed import suite
from rc_testbed.drivers.speed_profile import SpeedProfileConfig, lane_profile, target_speed
from rc_testbed.errors import TaskConfigError
from rc_testbed.world import track as T
from rc_testbed.world.layout import LayoutError, TrackLayout, load_layout, sample_spline, shipped_layouts
from rc_testbed.world.track_randomization import TrackRandomization, randomized_track
from rc_testbed.world.track_texture import CARPET_RGB, LINE_RGB, floor_extent_m, rasterize_track

LAYOUTS = ["hairpin", "oval", "s_bend"]


@pytest.fixture(scope="module", params=LAYOUTS)
def layout(request):
    return load_layout(request.param)


def test_the_shipped_layouts_are_the_three_named():
    assert shipped_layouts() == LAYOUTS


# ----- the spline -----------------------------------------------------------------------


def test_a_spline_through_points_of_a_circle_is_that_circle():
    theta = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    path = sample_spline(tuple((5 * np.cos(t), 5 * np.sin(t)) for t in theta), 0.05)
    assert path.length_m == pytest.approx(2 * np.pi * 5, rel=1e-4)
    np.testing.assert_allclose(np.hypot(path.x_m, path.y_m), 5.0, atol=1e-4)
    np.testing.assert_allclose(path.curvature_1pm, 0.2, rtol=0.01)
    np.testing.assert_allclose(np.diff(path.s_m), path.spacing_m, rtol=1e-12)


def test_the_spline_passes_through_every_point_and_closes_smoothly(layout):
    path = layout.path
    _, d = T.project(layout, *np.array(layout.points).T)
    assert np.abs(d).max() < 1e-6  # an interpolating spline
    # The seam: one point, heading a full turn on, curvature continuous like anywhere else.
    assert (path.x_m[-1], path.y_m[-1]) == (path.x_m[0], path.y_m[0])
    assert path.heading_rad[-1] - path.heading_rad[0] == pytest.approx(2 * np.pi)
    typical = np.abs(np.diff(path.curvature_1pm)).max()
    eps = 1e-6
    x0, y0, h0, k0 = T.centerline(layout, [layout.length_m - eps, eps])
    assert np.hypot(x0[1] - x0[0], y0[1] - y0[0]) < 3 * eps
    assert abs(T.wrap_angle(h0[1] - h0[0])) < 1e-6
    assert abs(k0[1] - k0[0]) <= typical


# ----- geometry, as tests/test_world_track.py does for the rectangle ----------------------


def dense_centerline(track, n):
    s = np.linspace(0.0, track.length_m, n, endpoint=False)
    x, y, heading, _ = T.centerline(track, s)
    return s, x, y, heading


def test_centerline_is_continuous_and_unit_speed(layout):
    s, x, y, heading = dense_centerline(layout, 200_000)
    step = np.hypot(np.diff(x, append=x[:1]), np.diff(y, append=y[:1]))
    np.testing.assert_allclose(step, layout.length_m / len(s), rtol=1e-3)
    direction = np.arctan2(np.diff(y), np.diff(x))
    assert np.abs(T.wrap_angle(direction - heading[:-1])).max() < 1e-3


def test_project_matches_brute_force_nearest_point(layout):
    s_ref, x_ref, y_ref, _ = dense_centerline(layout, 40_000)
    rng = np.random.default_rng(0)
    s0 = rng.uniform(0, layout.length_m, 500)
    d0 = rng.uniform(-1.5 * layout.half_width_m, 1.5 * layout.half_width_m, 500)
    x, y, _, _ = T.centerline(layout, s0, d0)
    s, d = T.project(layout, x, y)
    dist = np.hypot(x[:, None] - x_ref[None], y[:, None] - y_ref[None])
    nearest = dist.argmin(axis=1)
    spacing = layout.length_m / len(s_ref)
    assert np.abs(T.progress_delta(layout, s_ref[nearest], s)).max() < 2 * spacing
    np.testing.assert_allclose(np.abs(d), dist.min(axis=1), atol=1e-3)
    # Round trip: centerline(project(p)) is p.
    np.testing.assert_allclose(d, d0, atol=1e-9)
    assert np.abs(T.progress_delta(layout, s0, s)).max() < 1e-9


def test_one_pose_in_floats_gives_what_the_arrays_give(layout):
    rng = np.random.default_rng(2)
    s0, d0 = rng.uniform(0, layout.length_m, 200), rng.uniform(-1.2, 1.2, 200)
    x, y, heading, k = T.centerline(layout, s0, d0)
    s, d = T.project(layout, x, y)
    for i in range(0, 200, 7):
        assert [float(v) for v in T.centerline(layout, s0[i], d0[i])] == [x[i], y[i], heading[i], k[i]]
        assert [float(v) for v in T.project(layout, x[i], y[i])] == [s[i], d[i]]


def test_offset_curvature_and_heading_error_follow_the_centre_line(layout):
    s = np.linspace(0, layout.length_m, 997)
    _, _, _, k = T.centerline(layout, s)
    for lane in T.LANES:
        d = T.lane_center_offset(layout, lane)
        x, y, heading, k_lane = T.centerline(layout, s, d)
        np.testing.assert_allclose(k_lane, k / (1 - k * d), rtol=1e-12)
        _, d_back, error, _ = T.track_coordinates(layout, x, y, heading + 0.1)
        np.testing.assert_allclose(d_back, d, atol=1e-9)
        np.testing.assert_allclose(error, 0.1, atol=1e-9)
    # Left of the driving direction is the infield: the inner lane's path is the shorter.
    inner = np.hypot(*np.diff(T.centerline(layout, s, 0.45)[:2], axis=1)).sum()
    outer = np.hypot(*np.diff(T.centerline(layout, s, -0.45)[:2], axis=1)).sum()
    assert inner < outer


def test_progress_is_signed_across_the_seam(layout):
    L = layout.length_m
    assert T.progress_delta(layout, L - 0.2, 0.3) == pytest.approx(0.5)
    assert T.progress_delta(layout, 0.3, L - 0.2) == pytest.approx(-0.5)
    # Driven through the seam in world coordinates, projections add up to the distance.
    s = np.linspace(L - 3.0, L + 3.0, 301)
    x, y, _, _ = T.centerline(layout, s, 0.45)
    s_proj, _ = T.project(layout, x, y)
    assert np.sum(T.progress_delta(layout, s_proj[:-1], s_proj[1:])) == pytest.approx(6.0)


def test_sections_name_places_of_their_kind(layout):
    straights, corners = T.straight_midpoints(layout), T.corner_midpoints(layout)
    assert straights and corners
    for s in straights.values():
        assert T.segment_kind(layout, s) == "straight"
        assert abs(T.centerline(layout, s)[3]) < 0.02
    for s in corners.values():
        assert T.segment_kind(layout, s) == "corner"
    entries = T.corner_entries(layout)
    assert len(entries) >= len(corners) and np.all(T.segment_kind(layout, entries + 0.1) == "corner")


# ----- files ----------------------------------------------------------------------------


def test_a_csv_without_sections_gets_them_from_curvature_and_may_run_clockwise(tmp_path):
    oval = load_layout("oval")
    clockwise = [oval.points[0], *oval.points[1:][::-1]]
    path = tmp_path / "my_oval.csv"
    path.write_text("x_m,y_m\n# driven the other way round\n" + "".join(f"{x},{y}\n" for x, y in clockwise))
    layout = load_layout(path)
    assert layout.name == "my_oval" and layout.points == oval.points  # turned counter-clockwise
    kinds = [kind for _, kind, _ in layout.sections]
    assert sorted(kinds) == ["corner", "corner", "straight", "straight"]
    # Detected places sit where the file's named ones are: mid-straights and apexes.
    detected = sorted(f for _, _, f in layout.sections)
    named = sorted(f for _, _, f in oval.sections)
    assert np.abs(np.array(detected) - np.array(named)).max() < 0.01


def test_a_toml_layout_round_trips_through_to_dict_and_json(tmp_path):
    path = tmp_path / "square.toml"
    points = ", ".join(
        f"[{10 * np.cos(t):.4f}, {8 * np.sin(t):.4f}]" for t in np.linspace(0, 2 * np.pi, 16, endpoint=False)
    )
    path.write_text(
        f'name = "ellipse"\nlane_width_m = 0.8\npoints = [{points}]\n\n'
        '[[sections]]\nname = "east"\nkind = "corner"\nfraction = 0.0\n'
    )
    layout = load_layout(str(path))
    assert layout.lane_width_m == 0.8 and layout.sections == (("east", "corner", 0.0),)
    again = T.track_from_dict(json.loads(json.dumps(layout.to_dict())))
    assert again == layout and hash(again) == hash(layout)
    assert T.make_track({"layout": str(path), "lane_width_m": 0.7}).lane_width_m == 0.7
    bigger = T.make_track({"layout": str(path), "scale": 1.5})
    assert bigger.length_m == pytest.approx(1.5 * layout.length_m, rel=1e-6) and bigger.sections == layout.sections


def _bad(tmp_path, text, suffix=".toml"):
    path = tmp_path / f"bad{suffix}"
    path.write_text(text)
    with pytest.raises(LayoutError) as err:
        load_layout(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message
    return message


def _points(xy):
    return "points = [" + ", ".join(f"[{x:.4f}, {y:.4f}]" for x, y in xy) + "]\n"


def test_bad_layout_files_get_one_line_errors(tmp_path):
    theta = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    circle = [(8 * np.cos(t), 8 * np.sin(t)) for t in theta]
    assert "at least 4" in _bad(tmp_path, _points(circle[:3]))
    limacon = [((5 + 10 * np.cos(t)) * np.cos(t), (5 + 10 * np.cos(t)) * np.sin(t)) for t in theta]
    assert "crosses itself" in _bad(tmp_path, _points(limacon))
    u = np.linspace(0, 1, 20, endpoint=False)
    square = [
        *((10 * v, 0) for v in u),
        *((10, 10 * v) for v in u),
        *((10 - 10 * v, 10) for v in u),
        *((0, 10 - 10 * v) for v in u),
    ]
    assert "tighter than lane_width_m" in _bad(tmp_path, _points(square))  # sharp corners
    waist = [(12 * np.cos(t), np.sin(t) * (0.7 + 5 * np.cos(t) ** 2)) for t in theta]
    assert "edges overlap" in _bad(tmp_path, _points(waist))
    assert "unknown key" in _bad(tmp_path, _points(circle) + 'colour = "red"\n')
    assert "kinds are" in _bad(
        tmp_path, _points(circle) + '[[sections]]\nname = "a"\nkind = "chicane"\nfraction = 0.1\n'
    )
    assert "in [0, 1)" in _bad(
        tmp_path, _points(circle) + '[[sections]]\nname = "a"\nkind = "corner"\nfraction = 1.5\n'
    )
    assert "no `points`" in _bad(tmp_path, "name = 'empty'\n")
    assert "expected `x_m,y_m`" in _bad(tmp_path, "x_m,y_m\n0,0\n1,oops\n", suffix=".csv")
    oval_points = _points(load_layout("oval").points)
    straight = '[[sections]]\nname = "a"\nkind = "straight"\nfraction = 0.25\n'  # the oval's apex
    assert "marked straight but the centre line is a corner" in _bad(tmp_path, oval_points + straight)
    with pytest.raises(LayoutError, match=r"unknown track layout 'ovl'; shipped layouts are \['hairpin'"):
        load_layout("ovl")
    with pytest.raises(TaskConfigError, match="track/lane_keep: .*unknown track layout"):
        suite.make_config("track", "lane_keep", {"track": "ovl"})


# ----- the floor ------------------------------------------------------------------------


def test_the_floor_shows_lines_where_the_geometry_says(layout):
    px_per_m = 40.0
    image = rasterize_track(layout, px_per_m)
    half_x, half_y = floor_extent_m(layout)
    assert image.shape == (round(2 * half_y * px_per_m), round(2 * half_x * px_per_m), 3)

    def colours(s, d):
        x, y, _, _ = T.centerline(layout, s, d)
        cols = np.floor((x + half_x) * px_per_m).astype(int)
        rows = np.floor((half_y - y) * px_per_m).astype(int)
        return image[rows, cols].astype(float) / 255

    rng = np.random.default_rng(1)
    s = rng.uniform(0, layout.length_m, 400)
    line = np.array(LINE_RGB)
    edge = layout.half_width_m - 0.5 * layout.line_width_m
    for d in (edge, -edge):
        np.testing.assert_allclose(colours(s, d), np.broadcast_to(line, (len(s), 3)), atol=0.01)
    for d in (0.45, -0.45):  # lane centres: grey asphalt, no paint
        c = colours(s, d)
        assert np.all(np.abs(c - line).max(axis=1) > 0.3) and np.all(np.ptp(c, axis=1) < 0.1)
    dash = layout.dash_length_m
    k = np.arange(int(layout.length_m / (2 * dash)) - 1)
    np.testing.assert_allclose(colours((2 * k + 0.5) * dash, 0.0), np.broadcast_to(line, (len(k), 3)), atol=0.01)
    assert np.all(np.abs(colours((2 * k + 1.5) * dash, 0.0) - line).max(axis=1) > 0.3)
    carpet = colours(s, layout.half_width_m + 0.3)
    assert np.all(carpet[:, 1] > carpet[:, 0] + 0.1) and np.abs(carpet.mean(axis=0) - CARPET_RGB).max() < 0.05


@pytest.mark.render
def test_the_scene_shows_the_track_where_the_cars_drive_seen_from_above():
    import mujoco

    from rc_testbed.world.scene import SceneConfig, build_model

    layout = load_layout("hairpin")  # not symmetric: a floor mirrored in y would put the carpet here
    model = build_model(SceneConfig(track=layout, n_cars=1))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    camera = mujoco.MjvCamera()
    camera.type, camera.elevation, camera.azimuth, camera.distance = mujoco.mjtCamera.mjCAMERA_FREE, -90, 90, 40.0
    size = 480
    with mujoco.Renderer(model, size, size) as renderer:
        renderer.update_scene(data, camera)
        image = renderer.render().astype(float)
    half_view_m = camera.distance * np.tan(np.radians(model.vis.global_.fovy / 2))

    def pixels(s, d):
        x, y, _, _ = T.centerline(layout, s, d)
        rows = np.round(size / 2 - y / half_view_m * size / 2).astype(int)
        cols = np.round(size / 2 + x / half_view_m * size / 2).astype(int)
        return image[rows, cols]

    s = np.linspace(3.0, layout.length_m - 3.0, 60)  # away from the car at s = 0
    for d in (0.45, -0.45):
        asphalt = pixels(s, d)
        assert np.all(np.ptp(asphalt, axis=1) < 25), d  # grey
    for d in (2.0, -2.0):
        carpet = pixels(s, d)
        assert np.all(carpet[:, 1] > carpet[:, 0] + 20), d  # green


# ----- the speed profile ----------------------------------------------------------------


def test_the_layout_speed_profile_is_the_forward_backward_pass_and_respects_grip(layout):
    config = SpeedProfileConfig()
    path = layout.path
    for d in (0.45, -0.45):
        v = lane_profile(layout, d, config)[:-1]
        k = path.curvature_1pm[:-1]
        stretch = 1 - k * d
        ds = path.spacing_m * 0.5 * (stretch + np.roll(stretch, -1))
        ref = np.minimum(
            config.cruise_speed_mps, np.sqrt(config.a_lat_max_mps2 / np.maximum(np.abs(k / stretch), 1e-9))
        )
        n = len(ref)
        for i in range(2 * n - 1, -1, -1):  # braking, twice round
            ref[i % n] = min(ref[i % n], np.sqrt(ref[(i + 1) % n] ** 2 + 2 * config.decel_mps2 * ds[i % n]))
        for i in range(2 * n):  # accelerating
            ref[i % n] = min(ref[i % n], np.sqrt(ref[(i - 1) % n] ** 2 + 2 * config.accel_mps2 * ds[(i - 1) % n]))
        np.testing.assert_allclose(v, ref, atol=1e-9)
        assert np.all(v**2 * np.abs(k / stretch) <= config.a_lat_max_mps2 + 1e-9)
        s = np.linspace(0, layout.length_m, 333)
        np.testing.assert_allclose(target_speed(layout, s, d, config), np.interp(s, path.s_m, np.append(v, v[0])))


# ----- the suite, randomisation ---------------------------------------------------------


def test_task_configs_take_a_layout_by_name_dict_or_file_and_stay_hashable():
    by_name = suite.make_config("track", "overtake_corner", {"track": "s_bend"})
    by_dict = suite.make_config("track", "overtake_corner", {"track": {"layout": "s_bend"}})
    assert by_name == by_dict and hash(by_name) == hash(by_dict)
    assert isinstance(by_name.track, TrackLayout)
    json.dumps(by_name.track.to_dict())
    assert suite.make_config("track", "lane_keep", {"track": "rectangle"}).track == T.TrackConfig()
    # The scenario files' rectangle names (Case A "bottom", Case B "bottom_right") mean a layout's first
    # straight or corner; a section name picks that section.
    from rc_testbed.suite.track_tasks import location_s

    track = by_name.track
    assert location_s(track, by_name.location) == T.corner_midpoints(track)["turn_1"]
    assert location_s(track, "bottom") == location_s(track, "straight") == T.straight_midpoints(track)["home"]
    assert location_s(track, "dip") == T.corner_midpoints(track)["dip"]
    with pytest.raises(TaskConfigError, match="location must be one of"):
        suite.make_config("track", "overtake_corner", {"track": "s_bend", "location": "chicane"})


def test_randomized_tracks_stay_in_their_ranges_and_keep_their_places():
    spec = TrackRandomization()
    rng = np.random.default_rng(0)
    for _ in range(5):
        rect = randomized_track(T.TrackConfig(), rng, spec)
        assert spec.straight_x_m[0] <= rect.straight_x_m <= spec.straight_x_m[1]
        assert spec.corner_radius_m[0] <= rect.corner_radius_m <= spec.corner_radius_m[1]
        assert spec.lane_width_m[0] <= rect.lane_width_m <= spec.lane_width_m[1]
    base = load_layout("hairpin")
    variant = randomized_track(base, np.random.default_rng(3), spec)
    assert variant.sections == base.sections and variant != base
    scale = variant.points[5][0] / base.points[5][0]
    assert spec.layout_scale[0] <= scale <= spec.layout_scale[1]
    assert variant.length_m == pytest.approx(scale * base.length_m, rel=1e-6)
    assert randomized_track(base, np.random.default_rng(3), spec) == variant  # a pure function of the draw


# ----- experts, collection and evaluation on layouts ------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", LAYOUTS)
def test_the_lane_keeper_drives_a_full_lap_of_each_layout_in_its_lane(name):
    from drivers_harness import run

    from rc_testbed.drivers.lane_keeper import LaneKeeper
    from rc_testbed.world.fleet import CAR_HALF_WIDTH_M

    layout = load_layout(name)
    for lane in T.LANES:
        d0 = T.lane_center_offset(layout, lane)
        log = run([LaneKeeper(layout, lane)], [(0.0, d0, 3.0)], duration_s=layout.length_m / 4.0, track=layout)
        s, lateral = log.series(0, "s_m"), log.series(0, "lateral_m")
        assert np.sum(T.progress_delta(layout, s[:-1], s[1:])) > layout.length_m
        assert np.all(T.in_lane(layout, lateral, lane, CAR_HALF_WIDTH_M)), (name, lane, np.abs(lateral - d0).max())
        assert not any(log.contacts)


@pytest.mark.slow
@pytest.mark.parametrize("name,location", [("s_bend", "dip"), ("hairpin", "hairpin")])
def test_the_overtaking_expert_passes_in_a_layouts_corner_section(name, location):
    from rc_testbed.drivers.overtake import OvertakeDriver

    env = suite.load("track", "overtake_corner", task_kwargs={"random": 2, "track": name, "location": location})
    timestep = env.reset()
    track = env.physics.track
    assert T.segment_kind(track, env.physics.car_states()[1].s_m) == "corner"
    driver = OvertakeDriver(track, env.task.ego_lane)
    driver.reset(np.random.default_rng(0))
    while not timestep.last():
        states = env.physics.car_states()
        seen = env.task.driver_states(env.physics, states)
        out = driver.act(seen[0], seen[1:], env.physics.data.time)
        timestep = env.step([out.steering, out.throttle])
    assert env.task.status == "overtake_complete"


@pytest.mark.render
@pytest.mark.slow
def test_a_short_collection_on_a_layout_records_and_re_renders(tmp_path):
    import mujoco

    from rc_testbed.collect.episode import CollectConfig
    from rc_testbed.collect.runner import collect
    from rc_testbed.data import read_episode
    from rc_testbed.fisheye import FisheyeRenderer
    from rc_testbed.world.scene import SceneConfig, build_model

    out = tmp_path / "ds"
    config = CollectConfig(
        plan="overtake_corner",
        episodes=2,
        episode_seconds=1.2,
        seed=4,
        randomization=False,
        task_kwargs={"track": "hairpin"},
        track_randomization=True,
    )
    stats = collect(out, config, workers=1, progress=False)
    assert stats["episodes_recorded"] == 2
    base = load_layout("hairpin")
    for index in range(2):
        episode = read_episode(out / "episodes" / f"episode_{index:06d}.h5")
        attrs = episode["attrs"]
        track = T.track_from_dict(attrs["config"]["scene"]["track"])
        assert isinstance(track, TrackLayout) and track.sections == base.sections and track != base
        assert attrs["config"]["task_kwargs"]["location"] in T.corner_midpoints(base)
        lateral = episode["cars"][0]["track"][:, 1]
        assert np.all(np.abs(lateral) < track.half_width_m)
    # The stored state re-renders the stored frame on the stored (randomised) track.
    model = build_model(SceneConfig(n_cars=attrs["config"]["scene"]["n_cars"], track=track))
    data = mujoco.MjData(model)
    k = 15
    data.qpos[:] = episode["state"]["qpos"][k]
    mujoco.mj_forward(model, data)
    with FisheyeRenderer(model, ["car0/fisheye"]) as camera:
        image = camera.render(data)[0]
    assert np.abs(image.astype(int) - episode["cars"][0]["images"][k].astype(int)).mean() < 1.0


@pytest.mark.slow
def test_a_closed_loop_evaluation_on_a_layout_scores_the_expert(tmp_path):
    from rc_testbed.deploy.evaluate import EvalConfig, evaluate

    config = EvalConfig(
        task="overtake_straight", trials=2, trial_seconds=8.0, video_trial=None, task_kwargs={"track": "oval"}
    )
    results = evaluate("expert", config, tmp_path, progress=False)
    assert results["successful_overtakes"] == 2 and results["collisions"] == 0 and results["lane_departures"] == 0
    assert results["config"]["task_kwargs"] == {"track": "oval"}
    assert (tmp_path / "trajectories.png").stat().st_size > 10_000

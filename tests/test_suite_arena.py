"""arena/obstacle_avoid: moving obstacles, rangefinders, crash and recovery, seeding."""

from __future__ import annotations

import numpy as np
import pytest

from rc_testbed import suite
from rc_testbed.suite import arena
from rc_testbed.world.scene import set_car_pose


def _env(random=0, **kwargs):
    return suite.load("arena", "obstacle_avoid", task_kwargs={"random": random, **kwargs})


def _place_ego(env, x, y, yaw):
    physics = env.physics
    set_car_pose(physics.model.ptr, physics.data.ptr, 0, x, y, yaw)
    physics.forward()
    # Keep the task's odometry and stillness anchor at the new pose.
    env.task._last_xy = env.task._anchor_xy = np.array([x, y])


def test_registered_and_observations_match_spec():
    env = _env()
    ts = env.reset()
    spec = env.observation_spec()
    assert set(ts.observation) == set(spec)
    for key, value in ts.observation.items():
        assert value.shape == spec[key].shape and value.dtype == np.float64, key
        assert np.all(np.isfinite(value)), key
    r = ts.observation["rangefinder"]
    assert r.shape == (3,) and np.all((r >= 0) & (r <= 5.0))
    assert ("arena", "obstacle_avoid") in suite.ALL_TASKS


def test_advance_obstacles_bounces_inside():
    rng = np.random.default_rng(0)
    radii = np.array([0.2, 0.35, 0.5])
    pos = rng.uniform(-4, 4, (3, 2))
    vel = rng.uniform(-3, 3, (3, 2))
    speeds = np.linalg.norm(vel, axis=1)
    for _ in range(2000):
        pos, vel = arena.advance_obstacles(pos, vel, radii, 6.0, 0.04)
        assert np.all(np.abs(pos) + radii[:, None] <= 6.0 + 1e-9)
    np.testing.assert_allclose(np.linalg.norm(vel, axis=1), speeds)  # bounces keep the speed


def test_obstacles_move_and_stay_in_arena():
    env = _env(random=1, end_on_crash=False, other_car=False, obstacle_speed_mps=[0.8, 1.0])
    env.reset()
    task, physics = env.task, env.physics
    start = task.obstacle_pos.copy()
    half = task.config.half_m
    mocap = task._ids["mocap"]
    for _ in range(250):  # 10 s: each obstacle travels 8-10 m, so it meets a wall
        env.step([0.0, 0.0])
        assert np.all(np.abs(task.obstacle_pos) + task.radii[:, None] <= half + 1e-9)
        np.testing.assert_allclose(physics.data.mocap_pos[mocap, :2], task.obstacle_pos)
    travelled = np.linalg.norm(task.obstacle_pos - start, axis=1)
    assert np.all(travelled > 0.1)


@pytest.mark.parametrize("x0", [1.0, 3.0])
def test_rays_read_distance_to_a_wall(x0):
    env = _env(n_obstacles=0, other_car=False)
    env.reset()
    _place_ego(env, x0, 0.0, 0.0)  # facing the east wall at x = +6
    r = env.task.rangefinder(env.physics, noise=False)
    wall = env.task.config.half_m
    centre = wall - (x0 + 0.25)  # centre site 0.25 m ahead of the chassis origin
    diagonal = (wall - (x0 + 0.24)) * np.sqrt(2)  # left/right sites 0.24 m ahead, rays at 45 deg
    expected = np.minimum([diagonal, centre, diagonal], 5.0)
    np.testing.assert_allclose(r, expected, atol=0.02)


def test_beam_directions_fan_the_axis_evenly_about_up():
    dirs = arena.beam_directions(np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), 30.0, 5)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    np.testing.assert_allclose(dirs[:, 2], 0.0, atol=1e-12)  # a level car's fan stays horizontal
    np.testing.assert_allclose(np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0])), [-15, -7.5, 0, 7.5, 15])
    tilted = arena.beam_directions(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), 90.0, 3)
    h = np.sqrt(0.5)  # +-45 deg about z from +y, right-handed: negative angles turn towards +x
    np.testing.assert_allclose(tilted, [[h, h, 0], [0, 1, 0], [-h, h, 0]], atol=1e-12)


def test_a_beam_reads_its_nearest_ray_on_a_wall():
    env = _env(n_obstacles=0, other_car=False, rangefinder_beam_deg=30.0)
    env.reset()
    _place_ego(env, 3.0, 0.0, 0.0)  # facing the east wall at x = +6
    r = env.task.rangefinder(env.physics, noise=False)
    wall = env.task.config.half_m
    # The centre beam's nearest ray is its axis, normal to the wall; a side beam's is its
    # inner edge, 45 - 15 = 30 deg off the wall's normal (nearer than its axis at 45 deg).
    expected = [(wall - 3.24) / np.cos(np.radians(30)), wall - 3.25, (wall - 3.24) / np.cos(np.radians(30))]
    np.testing.assert_allclose(r, expected, atol=0.02)


def test_a_beam_sees_a_post_that_slips_between_thin_rays():
    readings = {}
    for beam in (0.0, 30.0):
        env = _env(n_obstacles=1, other_car=False, obstacle_speed_mps=[0.0, 0.0], rangefinder_beam_deg=beam)
        env.reset()
        _place_ego(env, -3.0, 0.0, 0.0)
        task, physics = env.task, env.physics
        post = np.array([-3.0 + 0.25 + 2.0 * np.cos(np.radians(12)), 2.0 * np.sin(np.radians(12))])
        task.obstacle_pos[0] = post  # the 0.2 m post, 12 deg left of the heading, 2 m from the bumper
        physics.data.mocap_pos[task._ids["mocap"][0], :2] = post
        physics.forward()
        readings[beam] = env.task.rangefinder(physics, noise=False)
    wall = 6.0 - (-3.0 + 0.25)
    np.testing.assert_allclose(readings[0.0][1], min(wall, 5.0), atol=0.02)  # the thin centre ray misses it
    assert 1.7 < readings[30.0][1] < 1.9  # the beam's 7.5 and 15 deg rays hit its near side


def test_a_miss_reads_the_maximum_range():
    env = _env(n_obstacles=0, other_car=False, rangefinder_max_m=2.0)
    env.reset()
    _place_ego(env, 0.0, 0.0, 0.3)
    np.testing.assert_allclose(env.task.rangefinder(env.physics, noise=False), 2.0)
    assert np.all(arena.rangefinder_metres(np.array([-1.0, 1.0, 9.0]), np.ones(3), 5.0) == [5.0, 1.0, 5.0])
    # A ray that ends on the floor is a miss.
    assert arena.rangefinder_metres(np.array([3.0]), np.array([0.0]), 5.0)[0] == 5.0


def test_driving_straight_into_a_wall_crashes():
    env = _env(n_obstacles=0, other_car=False)
    env.reset()
    _place_ego(env, 3.5, 0.0, 0.0)
    for _ in range(200):
        ts = env.step([0.0, 0.5])
        if ts.last():
            break
    assert env.task.status == "crashed"
    assert ts.discount == 0.0
    assert env.task.reward_terms[0]["crash"] == -env.task.config.crash_penalty
    assert env.task.progress_m[0] > 2.0


def test_recover_by_reversing_when_crashes_do_not_end():
    env = _env(n_obstacles=0, other_car=False, end_on_crash=False)
    env.reset()
    _place_ego(env, 4.0, 0.0, 0.0)
    for _ in range(100):
        env.step([0.0, 0.5])
        if env.task.crash_count:
            break
    assert env.task.crash_count == 1 and env.task.status == "running"
    x_at_wall = env.physics.car_state(0).x_m
    for _ in range(50):  # 2 s of reverse
        ts = env.step([0.0, -1.0])
    assert not ts.last()
    assert env.physics.car_state(0).x_m < x_at_wall - 0.5
    assert not env.task.in_contact


def test_immobilized_after_standing_still():
    env = _env(n_obstacles=0, other_car=False, immobilized_after_s=1.0)
    env.reset()
    for step in range(40):  # noqa: B007 (read after the loop)
        ts = env.step([0.0, 0.0])
        if ts.last():
            break
    assert env.task.status == "immobilized" and step == 24  # 25 control steps = 1 s


def _obstacle_track(seed, steps=40):
    env = _env(random=seed)
    env.reset()
    out = []
    for _ in range(steps):
        env.step([0.2, 0.3])
        out.append(env.task.obstacle_pos.copy())
    return np.array(out)


def test_same_seed_same_obstacles_different_seed_differs():
    a, b, c = _obstacle_track(7), _obstacle_track(7), _obstacle_track(8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_config_validation():
    with pytest.raises(ValueError, match="obstacle_shapes"):
        arena.ObstacleAvoidConfig(obstacle_shapes=("sphere",))
    with pytest.raises(ValueError, match="obstacle_speed_mps"):
        arena.ObstacleAvoidConfig(obstacle_speed_mps=(1.0, 0.5))
    with pytest.raises(ValueError, match="rangefinder_beam_deg"):
        arena.ObstacleAvoidConfig(rangefinder_beam_deg=120.0)
    with pytest.raises(ValueError, match="rangefinder_beam_rays"):
        arena.ObstacleAvoidConfig(rangefinder_beam_deg=20.0, rangefinder_beam_rays=1)

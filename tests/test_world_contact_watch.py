"""Contacts inside a control step: a brief touch between cars ends the episode as a crash."""

import mujoco
import numpy as np
import pytest

from rc_testbed import suite
from rc_testbed.world.contact_watch import MAX_CLOSING_SPEED_MPS, ContactWatch
from rc_testbed.world.scene import pose_on_track, set_car_pose

MAX_REACH_M = MAX_CLOSING_SPEED_MPS * 0.04  # one control step


def glancing_approach(lateral_offset_m: float, watch: bool = True, time_limit_s: float = 2.0):
    """The ego 1 m behind the stationary car, `lateral_offset_m` to its side, at 5 m/s.

    Car footprints are 0.30 m wide, so an offset just under that clips the other
    car's rear wheel and glances off within a few milliseconds.
    """
    env = suite.load(
        "track", "overtake_straight", task_kwargs={"random": 1, "gap_jitter_m": 0.0, "time_limit_s": time_limit_s}
    )
    env.reset()
    physics = env.physics
    if not watch:  # the behaviour before the watch: contacts read at the end of each control step only
        physics.contact_watch.in_reach = lambda data, duration_s: False
    other = physics.car_state(1)
    x, y, yaw = pose_on_track(physics.track, other.s_m - 1.0, other.lateral_m + lateral_offset_m)
    set_car_pose(physics.model.ptr, physics.data.ptr, 0, x, y, yaw, 5.0)
    mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
    return env


def drive_straight(env) -> int:
    steps = 1
    while not env.step([0.0, 0.5]).last():
        steps += 1
    return steps


@pytest.mark.parametrize("offset", [0.29, 0.295])
def test_a_touch_between_control_steps_is_a_crash(offset):
    missed = glancing_approach(offset, watch=False)
    drive_straight(missed)
    # Without per-step checks this clip is missed: the other car is knocked askew, yet
    # the trial runs to its time limit (what a closed-loop trial scored before).
    assert missed.task.status == "time_up"
    assert abs(missed.physics.car_state(1).yaw_rad) > 0.1

    env = glancing_approach(offset)
    steps = drive_straight(env)
    assert env.task.status == "crashed"
    assert steps < 10
    # The touch was over before the control step ended: only the per-step record has it.
    assert (0, 1) in env.physics.contacts()
    assert (0, 1) not in env.physics.fleet.contacts(env.physics.data.ptr)


def test_stepping_one_physics_step_at_a_time_changes_nothing():
    """The watch's per-step path reproduces the batched path bit for bit when nothing touches."""
    trajectories = []
    for watch_always in (False, True):
        env = suite.load("track", "overtake_straight", task_kwargs={"random": 3})
        env.reset()
        env.physics.contact_watch.in_reach = lambda data, duration_s, on=watch_always: on
        qpos = []
        for step in range(30):
            env.step([0.3 * np.sin(step / 5), 0.6])
            qpos.append(env.physics.data.qpos.copy())
        trajectories.append(np.array(qpos))
    np.testing.assert_array_equal(trajectories[0], trajectories[1])


def test_reach_is_false_when_cars_are_far_apart_and_true_when_close():
    env = suite.load("track", "overtake_straight", task_kwargs={"random": 0})
    env.reset()
    physics = env.physics
    watch = physics.contact_watch
    assert not watch.always and len(watch.obstacles) == 0  # the track has nothing else to hit
    assert not watch.in_reach(physics.data.ptr, 0.04)  # 8 m apart at the start
    other = physics.car_state(1)
    gap_m = 2 * watch.car_radii[0] + 0.5  # spheres 0.5 m apart
    x, y, yaw = pose_on_track(physics.track, other.s_m - gap_m, other.lateral_m)
    set_car_pose(physics.model.ptr, physics.data.ptr, 0, x, y, yaw, 0.0)
    mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
    assert watch.in_reach(physics.data.ptr, 0.04)  # 16 m/s closing covers 0.64 m
    assert not watch.in_reach(physics.data.ptr, 0.02)  # ... 0.32 m in 20 ms does not


def test_car_spheres_hold_every_car_geom_and_planes_are_always_in_reach():
    env = suite.load("track", "lane_keep")
    env.reset()
    physics = env.physics
    model, data = physics.model.ptr, physics.data.ptr
    handle = physics.fleet.handles[0]
    centre = data.xpos[handle.body_id]
    for g in handle.geom_ids:
        far = np.linalg.norm(data.geom_xpos[g] - centre) + model.geom_rbound[g]
        assert far <= physics.contact_watch.car_radii[0] + 1e-6

    spec = mujoco.MjSpec.from_string("""
        <mujoco><worldbody>
          <geom name="floor" type="plane" size="5 5 .1"/>
          <geom name="wall" type="plane" size="1 1 .1" pos="2 0 0" zaxis="1 0 0"/>
          <body name="car"><freejoint/><geom name="body" type="box" size=".2 .1 .05" pos="0 0 .1"/></body>
        </worldbody></mujoco>""")
    model = spec.compile()
    watch = ContactWatch(model, [1], [{2}], floor_geom=0)
    assert watch.always
    assert list(watch.obstacles) == [1]


def test_box_distance_matches_a_brute_force_reference():
    from rc_testbed.world.contact_watch import box_distances

    rng = np.random.default_rng(0)
    for _ in range(20):
        quat = rng.normal(size=4)
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, quat / np.linalg.norm(quat))
        rotation = rotation.reshape(3, 3)
        centre, half = rng.normal(size=3), rng.uniform(0.1, 2.0, 3)
        point = rng.normal(size=3) * 3
        # Brute force: the nearest of many points sampled on and in the box.
        grid = np.stack(np.meshgrid(*[np.linspace(-h, h, 41) for h in half], indexing="ij"), -1).reshape(-1, 3)
        nearest = np.min(np.linalg.norm(centre + grid @ rotation.T - point, axis=1))
        got = box_distances(point[None], centre[None], rotation[None], half[None])[0, 0]
        assert got <= nearest + 1e-9 and got >= nearest - 0.05 * half.max()


def test_arena_walls_are_in_reach_only_near_them():
    from rc_testbed.world.contact_watch import box_distances

    env = suite.load("arena", "obstacle_avoid_static")
    env.reset()
    physics = env.physics
    model, data = physics.model.ptr, physics.data.ptr
    watch = physics.contact_watch
    walls = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("wall_north", "wall_east")]
    assert set(walls) <= set(watch.boxes) and not watch.always  # walls are boxes, not huge spheres
    car = data.xpos[physics.fleet.handles[0].body_id][None]
    wall_gaps = (
        box_distances(car, data.geom_xpos[walls], data.geom_xmat[walls].reshape(-1, 3, 3), model.geom_size[walls])
        - watch.car_radii[0]
    )
    assert np.all(wall_gaps > MAX_REACH_M)  # the ego starts >= 1.5 m from every wall

    east = walls[1]
    x_face = data.geom_xpos[east][0] - model.geom_size[east][0]  # the wall's inner face
    set_car_pose(model, data, 0, x_face - 0.5, 0.0, 0.0, 0.0)
    mujoco.mj_forward(model, data)
    car = data.xpos[physics.fleet.handles[0].body_id][None]
    gap = box_distances(car, data.geom_xpos[[east]], data.geom_xmat[[east]].reshape(-1, 3, 3), model.geom_size[[east]])
    assert gap[0, 0] - watch.car_radii[0] < MAX_REACH_M  # now the wall itself is within reach
    assert watch.in_reach(data, 0.04)

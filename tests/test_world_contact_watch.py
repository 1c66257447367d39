"""Contacts inside a control step: a brief touch between cars ends the episode as a crash."""

import mujoco
import numpy as np
import pytest

from rc_testbed import suite
from rc_testbed.world.contact_watch import ContactWatch
from rc_testbed.world.scene import pose_on_track, set_car_pose


def glancing_approach(lateral_offset_m: float, watch: bool = True, time_limit_s: float = 2.0):
    """The ego 1 m behind the stationary car, `lateral_offset_m` to its side, at 5 m/s.

    Car footprints are 0.30 m wide, so an offset just under that clips the other
    car's rear wheel and glances off within a few milliseconds.
    """
    env = suite.load("track", "overtake_straight",
                     task_kwargs={"random": 1, "gap_jitter_m": 0.0, "time_limit_s": time_limit_s})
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

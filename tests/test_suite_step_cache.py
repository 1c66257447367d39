"""Car states are computed once per physical state, and never served stale."""

import mujoco
import numpy as np
import pytest

from rc_testbed import suite
from rc_testbed.world.scene import set_car_pose


@pytest.fixture
def two_cars():
    """`overtake_straight` reset: car 0 behind car 1, both on the track."""
    env = suite.load("track", "overtake_straight", task_kwargs={"random": 0})
    env.reset()
    yield env
    env.close()


def test_a_state_set_by_hand_is_seen_at_once_and_repeated_reads_agree(two_cars):
    physics = two_cars.physics
    first = physics.car_states()
    assert physics.car_states() == first
    assert physics.car_states() is not physics.car_states()  # callers get their own list
    set_car_pose(physics.model.ptr, physics.data.ptr, 0, 1.0, -10.0, 0.0, 2.0)  # same time, new pose
    moved = physics.car_states()[0]
    assert (moved.x_m, moved.y_m) == (1.0, -10.0) and moved != first[0]
    two_cars.step(np.array([0.0, 0.5]))
    assert physics.car_states()[0].x_m != moved.x_m
    assert physics.car_states() == physics.fleet.states(physics.data.ptr)


def test_contacts_are_read_once_per_state_and_follow_a_state_set_by_hand(two_cars):
    physics = two_cars.physics
    assert physics.contacts() == []
    # Car 0 dropped onto car 1 (same time, new pose): the next read must see the touch.
    other = physics.car_states()[1]
    set_car_pose(physics.model.ptr, physics.data.ptr, 0, other.x_m + 0.2, other.y_m, other.yaw_rad)
    mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
    assert physics.contacts() == [(0, 1)]
    assert physics.contacts() is not physics.contacts()  # callers get their own list
    assert physics.contacts() == physics.fleet.contacts(physics.data.ptr)


def test_an_invalid_physics_state_still_raises_dm_controls_physics_error():
    from dm_control.rl.control import PhysicsError

    env = suite.load("track", "lane_keep", task_kwargs={"random": 0})
    try:
        env.reset()
        env.physics.data.qvel[:] = np.nan  # MuJoCo warns (bad qvel) and resets the data
        with pytest.raises(PhysicsError, match="Physics state is invalid. Warning"):
            env.physics.step(20)
        env.reset()
        env.physics.data.qvel[:] = np.nan
        with env.physics.suppress_physics_errors():
            env.physics.step(20)  # logged, not raised: dm_control's contract
    finally:
        env.close()


def test_a_driver_blind_to_other_cars_gets_none_and_only_its_own_car_is_predicted(two_cars, monkeypatch):
    physics, task = two_cars.physics, two_cars.task
    predicted = []
    original = physics.predicted_states
    monkeypatch.setattr(
        physics,
        "predicted_states",
        lambda states, h: predicted.append([s.index for s in states]) or original(states, h),
    )
    leader = task._drivers[1]
    seen = []
    monkeypatch.setattr(
        leader, "act", lambda ego, others, t, act=leader.act: seen.append(others) or act(ego, others, t)
    )
    two_cars.step(np.array([0.0, 0.5]))
    assert predicted == [[1]] and seen == [[]]  # the lane-keeping leader ignores car 0

    class Watcher:  # no `sees_others`: a driver sees every car, predicted one delay ahead
        def reset(self, rng):
            pass

        def act(self, ego, others, time_s):
            watched.append((ego.index, [o.index for o in others]))
            return leader.act(ego, (), time_s)

    watched: list = []
    task._drivers[1] = Watcher()
    predicted.clear()
    two_cars.step(np.array([0.0, 0.5]))
    assert predicted == [[0, 1]] and watched == [(1, [0])]

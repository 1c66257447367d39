"""Car states are computed once per physical state, and never served stale."""

import numpy as np

from rc_testbed import suite
from rc_testbed.world.scene import set_car_pose


def test_a_state_set_by_hand_is_seen_at_once_and_repeated_reads_agree():
    env = suite.load("track", "overtake_straight", task_kwargs={"random": 0})
    try:
        env.reset()
        physics = env.physics
        first = physics.car_states()
        assert physics.car_states() == first
        assert physics.car_states() is not physics.car_states()  # callers get their own list
        set_car_pose(physics.model.ptr, physics.data.ptr, 0, 1.0, -10.0, 0.0, 2.0)  # same time, new pose
        moved = physics.car_states()[0]
        assert (moved.x_m, moved.y_m) == (1.0, -10.0) and moved != first[0]
        env.step(np.array([0.0, 0.5]))
        assert physics.car_states()[0].x_m != moved.x_m
        assert physics.car_states() == physics.fleet.states(physics.data.ptr)
    finally:
        env.close()

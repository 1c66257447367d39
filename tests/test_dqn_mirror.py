"""Mirror augmentation: the state and action mirror match the arena's own left-right symmetry."""

from __future__ import annotations

import numpy as np

from rc_testbed.dqn import DQNConfig
from rc_testbed.dqn.actions import LEFT, REVERSE, RIGHT, STRAIGHT, action_to_command, mirror_actions
from rc_testbed.dqn.agent import LEGACY_DEFAULTS
from rc_testbed.dqn.env import make_env, mirror_states, state_vector, with_rates
from rc_testbed.dqn.replay import mirror_half


def test_mirrored_history_is_the_history_of_mirrored_readings():
    rng = np.random.default_rng(0)
    frames = rng.random((5, 3, 4)).astype(np.float32)  # newest first: left, centre, right, speed
    swapped = frames[:, :, [2, 1, 0, 3]]
    np.testing.assert_allclose(mirror_states(with_rates(frames, 5.0)), with_rates(swapped, 5.0), atol=1e-6)
    states = with_rates(frames, 5.0)
    np.testing.assert_array_equal(mirror_states(mirror_states(states)), states)


def test_mirrored_actions_swap_left_and_right_only():
    assert mirror_actions([LEFT, STRAIGHT, RIGHT, REVERSE]).tolist() == [RIGHT, STRAIGHT, LEFT, REVERSE]


def test_mirror_half_flips_about_half_and_keeps_rewards():
    n = 2000
    rng = np.random.default_rng(1)
    states = rng.random((n, 7)).astype(np.float32)
    batch = {
        "states": states,
        "next_states": states + 1,
        "actions": rng.integers(0, 4, n),
        "rewards": rng.random(n).astype(np.float32),
        "terminals": np.zeros(n, np.float32),
        "steps": np.full(n, 3),
    }
    out = mirror_half(batch, np.random.default_rng(2))
    flipped = np.any(out["states"] != batch["states"], axis=1)
    assert 0.45 < flipped.mean() < 0.55
    np.testing.assert_array_equal(out["states"][flipped], mirror_states(states[flipped]))
    np.testing.assert_array_equal(out["next_states"][flipped], mirror_states(states[flipped] + 1))
    np.testing.assert_array_equal(out["actions"][flipped], mirror_actions(batch["actions"][flipped]))
    np.testing.assert_array_equal(out["actions"][~flipped], batch["actions"][~flipped])
    for key in ("rewards", "terminals", "steps"):
        np.testing.assert_array_equal(out[key], batch[key])


def _drive(env, action: int, steps: int = 25):
    """Ego pose in its start frame and the last readings after `steps` of `action` from a fixed start."""
    from rc_testbed.world.scene import set_car_pose

    env.task.random.seed(3)
    env.reset()
    physics = env.physics
    # Alone, facing +x from the centre; the wall ahead is 6 m away, both side walls equally far.
    set_car_pose(physics.model.ptr, physics.data.ptr, 0, 0.0, 0.0, 0.0, 0.0)
    env.task._last_xy = np.zeros(2)
    ts = None
    for _ in range(steps):
        ts = env.step(action_to_command(action))
    ego = env.task.car_states(physics)[0]
    return np.array([ego.x_m, ego.y_m, ego.yaw_rad]), state_vector(ts.observation, 5.0)


def test_the_arena_is_mirror_symmetric_for_the_action_mirror():
    env = make_env(0, {"n_obstacles": 0, "other_car": False, "time_limit_s": 5.0})
    try:
        left_pose, left_state = _drive(env, LEFT)
        right_pose, right_state = _drive(env, RIGHT)
    finally:
        env.close()
    assert left_pose[1] > 0.3 and left_pose[2] > 0.3  # it did turn left
    # Turning right is turning left seen in a mirror (y and yaw negated) ...
    np.testing.assert_allclose(right_pose, left_pose * [1, -1, -1], atol=0.02)
    # ... and so are the readings it ends with.
    np.testing.assert_allclose(right_state, mirror_states(left_state[None])[0], atol=0.02)


def test_runs_saved_before_the_mirror_load_without_it():
    assert LEGACY_DEFAULTS["mirror"] is False
    assert DQNConfig.from_dict({"frames": 10}).mirror is False


def test_the_mirror_swaps_the_last_actions_left_and_right_too():
    from rc_testbed.dqn.env import StateHistory

    h = StateHistory(1, 2, 5.0, last_action=True)
    h.reset(0, np.array([0.2, 0.5, 0.9, 0.4], np.float32))
    state = h.push(0, np.array([0.1, 0.5, 0.8, 0.4], np.float32), LEFT)
    mirrored = mirror_states(state[None], last_action=True)[0]
    np.testing.assert_allclose(mirrored[:4], state[[2, 1, 0, 3]])
    np.testing.assert_allclose(mirrored[4:7], state[[6, 5, 4]])
    np.testing.assert_array_equal(mirrored[7:], np.eye(4)[RIGHT])

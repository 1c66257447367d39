"""The pieces added for stable learning: n-step windows, reading rates, schedules, old checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rc_testbed.dqn import DQNAgent, DQNConfig, td_targets
from rc_testbed.dqn.agent import LEGACY_DEFAULTS, GreedyPolicy, lr_at
from rc_testbed.dqn.env import SPEED_SCALE_MPS, StateHistory, VecArena, make_env, run_episode, state_dim, with_rates
from rc_testbed.dqn.replay import NStepWindows, ReplayBuffer, discounted_sum
from rc_testbed.suite.base import CONTROL_TIMESTEP_S


def _s(k: float) -> np.ndarray:
    return np.full(4, k, dtype=np.float32)


def test_full_window_gives_an_n_step_transition_by_hand():
    w = NStepWindows(1, 3, gamma=0.5)
    assert w.add(0, _s(0), 0, 1.0, _s(1), 0.0, False) == []
    assert w.add(0, _s(1), 1, 2.0, _s(2), 0.0, False) == []
    ((s, a, ret, s3, terminal, steps),) = w.add(0, _s(2), 2, 4.0, _s(3), 0.0, False)
    # 1 + 0.5 * 2 + 0.25 * 4 = 3, from s0 to s3, bootstrapped with gamma^3.
    assert (s[0], a, ret, s3[0], terminal, steps) == (0, 0, pytest.approx(3.0), 3, 0.0, 3)


def test_episode_end_flushes_the_window_with_the_steps_left_and_its_terminal_flag():
    w = NStepWindows(2, 3, gamma=0.5)
    w.add(1, _s(0), 0, 1.0, _s(1), 0.0, False)
    out = w.add(1, _s(1), 1, 2.0, _s(9), 1.0, True)  # crash on the second step
    assert [(t[0][0], t[2], t[3][0], t[4], t[5]) for t in out] == [(0, 2.0, 9, 1.0, 2), (1, 2.0, 9, 1.0, 1)]
    assert w.windows[1] == type(w.windows[1])() and w.windows[0] == type(w.windows[0])()
    # A time limit ends the episode without a terminal: the last state is still bootstrapped.
    w.add(0, _s(0), 0, 1.0, _s(5), 0.0, True)
    assert w.windows[0] == type(w.windows[0])()


def test_one_step_windows_pass_transitions_through():
    w = NStepWindows(1, 1, gamma=0.9)
    ((s, a, ret, s1, terminal, steps),) = w.add(0, _s(0), 3, 0.5, _s(1), 0.0, False)
    assert (s[0], a, ret, s1[0], terminal, steps) == (0, 3, 0.5, 1, 0.0, 1)


def test_discounted_sum_and_bad_n():
    assert discounted_sum([1.0, 1.0, 1.0], 0.5) == pytest.approx(1.75)
    with pytest.raises(ValueError, match="n_step"):
        NStepWindows(1, 0, 0.9)


def test_td_targets_discount_by_gamma_to_the_steps():
    r = torch.tensor([1.0, 1.0])
    done = torch.tensor([0.0, 0.0])
    q = torch.tensor([[2.0, 0.0], [2.0, 0.0]])
    steps = torch.tensor([1.0, 3.0])
    torch.testing.assert_close(td_targets(r, done, q, 0.5, steps=steps), torch.tensor([2.0, 1.25]))


def test_replay_keeps_the_steps_of_each_transition():
    buf = ReplayBuffer(4, 4)
    buf.add(_s(0), 0, 1.0, _s(1), 0.0, 3)
    buf.add(_s(1), 0, 1.0, _s(2), 0.0)
    assert list(buf.steps[:2]) == [3.0, 1.0]
    assert buf.sample(5, np.random.default_rng(0))["steps"].shape == (5,)


def test_rates_are_reading_changes_in_units_of_three_metres_per_second():
    max_m = 5.0
    # Centre ray: 2.0 m then 1.88 m one control step later: closing at 3 m/s -> rate -1.
    older = np.array([1.0, 2.0 / max_m, 1.0, 0.5])
    newer = np.array([1.0, 1.88 / max_m, 1.0, 0.5])
    v = with_rates(np.stack([newer, older])[None], max_m)[0]
    assert v.shape == (state_dim(2),) == (7,)
    np.testing.assert_allclose(v[:4], newer, rtol=1e-6)  # the current state first: the rule reads it
    np.testing.assert_allclose(v[4:], [0.0, -0.12 / CONTROL_TIMESTEP_S / SPEED_SCALE_MPS, 0.0], rtol=1e-4)
    jump = with_rates(np.stack([np.zeros(4), np.ones(4)])[None], max_m)[0]
    np.testing.assert_allclose(jump[4:], [-2.0] * 3)  # a ray jumping from a miss onto an obstacle is clipped


def test_state_history_resets_to_zero_rates_and_shifts():
    h = StateHistory(2, 3, 5.0)
    assert np.all(h.reset(1, _s(0.5))[4:] == 0)
    h.push(1, _s(0.5))
    v = h.push(1, _s(0.4))
    assert v.shape == (10,) and v[0] == pytest.approx(0.4)
    assert v[4] < 0 and v[7] == 0  # newest rate: falling readings; the older one: none
    with pytest.raises(ValueError, match="history"):
        StateHistory(1, 0, 5.0)


def test_vec_arena_and_run_episode_give_the_same_history_states():
    task = {"time_limit_s": 1.0}
    envs = VecArena(1, seed=0, task_kwargs=task, history=3)
    states = envs.reset()
    assert states.shape == (1, 10) and np.all(states[0, 4:] == 0)
    for _ in range(3):
        states, next_states, *_ = envs.step([1])
    assert next_states.shape == (1, 10)
    envs.close()

    seen = []

    class Straight:
        history = 3

        def __call__(self, state):
            seen.append(state)
            return 1

    env = make_env(0, task)
    run_episode(env, Straight(), 7)
    env.close()
    seen = np.array(seen)  # (steps, 10)
    assert seen.shape[1] == 10 and np.all(seen[0, 4:] == 0)
    # Each state's newest rates are the change of its readings since the state before.
    scale = 5.0 / (CONTROL_TIMESTEP_S * SPEED_SCALE_MPS)
    expected = np.clip((seen[1:, :3] - seen[:-1, :3]) * scale, -2, 2)
    np.testing.assert_allclose(seen[1:, 4:7], expected, atol=1e-4)
    np.testing.assert_allclose(seen[2:, 7:10], seen[1:-1, 4:7], atol=1e-6)  # and the older ones shift along


def test_learning_rate_decays_linearly_to_lr_end():
    c = DQNConfig(frames=11_000, observe_frames=1000, lr=1e-3, lr_end=1e-4)
    assert lr_at(0, c) == pytest.approx(1e-3) and lr_at(6000, c) == pytest.approx(5.5e-4)
    assert lr_at(11_000, c) == pytest.approx(1e-4)
    assert lr_at(5000, DQNConfig(lr=3e-4, lr_end=None)) == 3e-4
    with pytest.raises(ValueError, match="lr_end"):
        DQNConfig(lr=1e-4, lr_end=1e-3)


def test_a_checkpoint_saved_before_history_and_n_step_loads_as_it_was_trained(tmp_path):
    config = DQNConfig(hidden=(8,), history=1, n_step=1, lr_end=None)
    agent = DQNAgent(config)
    path = agent.save(tmp_path / "old.pt", frame=0)
    payload = torch.load(path, weights_only=True)
    for key in LEGACY_DEFAULTS:  # what an older version wrote: none of the new fields
        del payload["config"][key]
    torch.save(payload, path)
    loaded = DQNAgent.load(path)
    assert (loaded.config.history, loaded.config.n_step, loaded.config.lr_end) == (1, 1, None)
    assert GreedyPolicy(loaded).history == 1
    state = np.random.default_rng(0).random(4, dtype=np.float32)
    assert loaded.greedy(state) == agent.greedy(state)


def test_bad_settings_are_refused_in_one_line():
    for kwargs, message in (({"n_step": 0}, "n_step"), ({"history": 0}, "history")):
        with pytest.raises(ValueError, match=message):
            DQNConfig(**kwargs)


def test_last_action_ends_the_state_as_a_one_hot_cleared_at_reset():
    h = StateHistory(2, 2, 5.0, last_action=True)
    assert state_dim(2, last_action=True) == 11
    first = h.reset(0, _s(0.5))
    assert first.shape == (11,) and np.all(first[7:] == 0)  # no action yet
    v = h.push(0, _s(0.4), 2)
    np.testing.assert_array_equal(v[7:], [0, 0, 1, 0])
    np.testing.assert_array_equal(h.push(0, _s(0.3), 0)[7:], [1, 0, 0, 0])
    assert np.all(h.push(1, _s(0.3), 3)[7:] == [0, 0, 0, 1])  # each copy keeps its own
    assert np.all(h.reset(0, _s(0.5))[7:] == 0)
    with pytest.raises(ValueError, match="action"):
        h.push(0, _s(0.3))


def test_vec_arena_and_run_episode_feed_the_action_just_taken():
    envs = VecArena(1, seed=0, task_kwargs={"time_limit_s": 1.0}, history=1, last_action=True)
    assert envs.reset().shape == (1, 8)
    _, next_states, *_ = envs.step([2])
    np.testing.assert_array_equal(next_states[0, 4:], [0, 0, 1, 0])
    envs.close()

    seen, taken = [], iter([0, 2, 1, 3, 1, 1, 1, 1] * 10)

    class Policy:
        history, last_action = 1, True

        def __call__(self, state):
            seen.append(state)
            return next(taken)

    env = make_env(0, {"time_limit_s": 0.3})
    run_episode(env, Policy(), 7)
    env.close()
    assert np.all(seen[0][4:] == 0)
    np.testing.assert_array_equal(np.array(seen[1:4])[:, 4:], np.eye(4)[[0, 2, 1]])


def test_action_repeat_holds_each_decision_for_k_control_steps():
    from rc_testbed.dqn.agent import DQNConfig, decision_gamma

    assert decision_gamma(DQNConfig(gamma=0.99, action_repeat=4)) == pytest.approx(0.99**4)
    with pytest.raises(ValueError, match="action_repeat"):
        DQNConfig(action_repeat=0)
    # 0.6 s episodes: 15 control steps, so decisions of 4 end with a short one.
    envs = VecArena(1, seed=0, task_kwargs={"time_limit_s": 0.6}, action_repeat=4)
    envs.reset()
    taken = []
    for _ in range(4):
        *_, finished = envs.step([1])
        taken.append(int(envs.control_steps[0]))
    assert taken == [4, 4, 4, 3] and finished and finished[0].steps == 15
    envs.close()

    class Straight:
        action_repeat = 4

        def __call__(self, state):
            return 1

    env = make_env(0, {"time_limit_s": 0.6})
    frames = []
    held = run_episode(env, Straight(), 7, on_step=lambda e: frames.append(e.physics.data.time))
    assert len(frames) == 15  # a video of a held action still gets every control step
    plain = run_episode(env, lambda state: 1, 7)
    env.close()
    assert held.steps == plain.steps == 15
    assert held.distance_m == pytest.approx(plain.distance_m)  # the same drive, decided less often


def test_rates_stay_per_control_step_when_frames_are_decisions_apart():
    from rc_testbed.dqn.agent import DQNAgent, DQNConfig, GreedyPolicy, rate_steps

    max_m = 5.0
    older = np.array([1.0, 2.0 / max_m, 1.0, 0.5])
    newer = np.array([1.0, 1.52 / max_m, 1.0, 0.5])  # 0.48 m closer over 4 control steps: 3 m/s
    held = with_rates(np.stack([newer, older])[None], max_m, steps_apart=4)[0]
    assert held[5] == pytest.approx(-1.0, rel=1e-4)  # the same -1 a per-step frame pair gives at 3 m/s
    assert with_rates(np.stack([newer, older])[None], max_m)[0][5] == -2.0  # per decision: clipped
    h = StateHistory(1, 2, max_m, steps_apart=4)
    h.reset(0, older.astype(np.float32))
    assert h.push(0, newer.astype(np.float32))[5] == pytest.approx(-1.0, rel=1e-4)
    assert rate_steps(DQNConfig(rates_per_step=True, action_repeat=4)) == 4
    assert rate_steps(DQNConfig(action_repeat=4)) == 1  # the defaults: rates per decision
    # Agents saved before the option saw per-decision rates, and keep seeing them.
    old = {k: v for k, v in DQNConfig().to_dict().items() if k != "rates_per_step"}
    assert GreedyPolicy(DQNAgent(DQNConfig.from_dict(old))).rate_steps == 1

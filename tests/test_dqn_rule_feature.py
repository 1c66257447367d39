"""The hand rule's advice in the agent's state (DQNConfig.rule_feature): layout, config, closed loop."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rc_testbed.dqn import DQNAgent, DQNConfig
from rc_testbed.dqn.actions import LEFT, N_ACTIONS, RIGHT, STRAIGHT
from rc_testbed.dqn.agent import GreedyPolicy
from rc_testbed.dqn.env import StateHistory, VecArena, make_env, run_episode, state_dim
from rc_testbed.dqn.rule import rule_action

TASK = {"n_obstacles": 1, "other_car": False, "time_limit_s": 4.0}


def _frame(left: float, centre: float, right: float) -> np.ndarray:
    return np.array([left, centre, right, 0.5], dtype=np.float32)


def test_the_state_ends_with_the_rules_action_on_the_newest_readings():
    assert state_dim(3, rule_feature=True) == 4 + 6 + N_ACTIONS
    assert state_dim(3, last_action=True, rule_feature=True) == 4 + 6 + 2 * N_ACTIONS
    h = StateHistory(1, 3, 5.0, last_action=True, rule_feature=True)
    v = h.reset(0, _frame(1.0, 1.0, 1.0))
    np.testing.assert_array_equal(v[-N_ACTIONS:], np.eye(N_ACTIONS)[STRAIGHT])  # all clear
    np.testing.assert_array_equal(v[-2 * N_ACTIONS : -N_ACTIONS], 0)  # no previous action yet
    v = h.push(0, _frame(0.1, 0.8, 0.9), LEFT)  # nearest on the left: the rule turns right
    np.testing.assert_array_equal(v[-N_ACTIONS:], np.eye(N_ACTIONS)[RIGHT])
    np.testing.assert_array_equal(v[-2 * N_ACTIONS : -N_ACTIONS], np.eye(N_ACTIONS)[LEFT])
    np.testing.assert_array_equal(v[:4], _frame(0.1, 0.8, 0.9))  # the rule baseline reads these
    assert rule_action(v) == RIGHT
    arena = VecArena(2, 0, TASK, history=2, rule_feature=True)
    try:
        states = arena.reset()
        assert states.shape == (2, state_dim(2, rule_feature=True))
        for s in states:
            assert s[-N_ACTIONS:].sum() == 1.0 and s[-N_ACTIONS:].argmax() == rule_action(s)
    finally:
        arena.close()


def test_rule_feature_is_refused_with_mirror_and_old_runs_load_without_it():
    with pytest.raises(ValueError, match="mirror"):
        DQNConfig(rule_feature=True, mirror=True, demo_frames=0)
    legacy = {k: v for k, v in DQNConfig().to_dict().items() if k != "rule_feature"}
    assert DQNConfig.from_dict(legacy).rule_feature is False


def test_an_agent_that_follows_its_advice_drives_exactly_as_the_rule():
    # A network whose Q-values are the advice one-hot: its greedy action is always the rule's.
    config = DQNConfig(hidden=(N_ACTIONS,), history=3, action_repeat=1, rule_feature=True, task_kwargs=TASK)
    agent = DQNAgent(config)
    dim = state_dim(3, rule_feature=True)
    with torch.no_grad():
        first, last = agent.online.net[0], agent.online.net[-1]
        first.weight.zero_()
        first.bias.zero_()
        first.weight[:, dim - N_ACTIONS :] = torch.eye(N_ACTIONS)
        last.weight.copy_(torch.eye(N_ACTIONS))
        last.bias.zero_()
    policy = GreedyPolicy(agent)
    taken: list[int] = []

    def recorded_rule(state):
        taken.append(rule_action(state))
        return taken[-1]

    env = make_env(0, {**TASK, "time_limit_s": 8.0})
    try:
        for seed in (20_000, 20_001):
            a, b = run_episode(env, policy, seed), run_episode(env, recorded_rule, seed)
            assert (a.distance_m, a.steps, a.status) == (b.distance_m, b.steps, b.status)
    finally:
        env.close()
    assert len(set(taken)) >= 2, "the rule never turned: the test would not tell advice from driving straight"

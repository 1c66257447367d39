"""DQN pieces: action mapping, replay ring, TD targets, target-network updates, checkpoints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from rc_testbed.dqn import (
    ACTION_NAMES,
    ActionConfig,
    DQNAgent,
    DQNConfig,
    ReplayBuffer,
    action_to_command,
    epsilon_at,
    rule_action,
    soft_update,
    td_targets,
)


def test_action_mapping():
    c = ActionConfig(forward_throttle=0.4, steer=0.9, reverse_throttle=-0.5)
    assert ACTION_NAMES == ("left", "straight", "right", "reverse")
    np.testing.assert_allclose(action_to_command(0, c), [0.9, 0.4])  # + steering is left
    np.testing.assert_allclose(action_to_command(1, c), [0.0, 0.4])
    np.testing.assert_allclose(action_to_command(2, c), [-0.9, 0.4])
    np.testing.assert_allclose(action_to_command(3, c), [0.0, -0.5])
    for a in range(4):
        assert np.all(np.abs(action_to_command(a)) <= 1)
    with pytest.raises(ValueError, match="action must be in 0..3"):
        action_to_command(4)
    with pytest.raises(ValueError):
        ActionConfig(reverse_throttle=0.2)


def test_replay_capacity_shapes_and_wraparound():
    buf = ReplayBuffer(capacity=5, state_dim=4)
    for k in range(3):
        buf.add(np.full((2, 4), k), [k, k], [k, k], np.full((2, 4), k + 0.5), [0, 1])
    assert len(buf) == 5 and buf.cursor == 1  # 6 written into 5 slots: the oldest (slot 0) overwritten
    np.testing.assert_array_equal(buf.actions, [2, 0, 1, 1, 2])
    batch = buf.sample(7, np.random.default_rng(0))
    assert batch["states"].shape == (7, 4) and batch["next_states"].shape == (7, 4)
    assert batch["actions"].shape == batch["rewards"].shape == batch["terminals"].shape == (7,)
    assert batch["states"].dtype == np.float32 and batch["actions"].dtype == np.int64
    np.testing.assert_allclose(batch["next_states"], batch["states"] + 0.5)  # rows stay aligned
    with pytest.raises(ValueError):
        ReplayBuffer(4, 4).sample(1, np.random.default_rng(0))


def test_single_transition_add():
    buf = ReplayBuffer(3, 4)
    buf.add(np.ones(4), 2, 1.0, np.zeros(4), 1.0)
    assert len(buf) == 1 and buf.actions[0] == 2 and buf.terminals[0] == 1


def test_td_targets_terminal_and_double():
    r = torch.tensor([1.0, 1.0])
    done = torch.tensor([0.0, 1.0])
    q_target = torch.tensor([[1.0, 5.0], [2.0, 3.0]])
    q_online = torch.tensor([[9.0, 0.0], [0.0, 9.0]])
    torch.testing.assert_close(td_targets(r, done, q_target, 0.5), torch.tensor([3.5, 1.0]))
    # Double DQN: the online net picks action 0 in row 0, so the target values it at 1.
    torch.testing.assert_close(td_targets(r, done, q_target, 0.5, q_online), torch.tensor([1.5, 1.0]))


def _batch(n=32, seed=0):
    rng = np.random.default_rng(seed)
    return {
        "states": rng.random((n, 4), dtype=np.float32),
        "actions": rng.integers(0, 4, n),
        "rewards": rng.random(n, dtype=np.float32),
        "next_states": rng.random((n, 4), dtype=np.float32),
        "terminals": np.zeros(n, dtype=np.float32),
    }


def _params(net):
    return torch.cat([p.detach().flatten() for p in net.parameters()])


def test_hard_target_update_every_k():
    agent = DQNAgent(DQNConfig(hidden=(16, 16), target_update_every=3, lr=1e-2, tau=None, history=1))
    start = _params(agent.target).clone()
    agent.update(_batch())
    agent.update(_batch(seed=1))
    torch.testing.assert_close(_params(agent.target), start)  # frozen between copies
    assert not torch.equal(_params(agent.online), start)
    agent.update(_batch(seed=2))  # third update: copy
    torch.testing.assert_close(_params(agent.target), _params(agent.online))


def test_polyak_update():
    torch.manual_seed(0)
    agent = DQNAgent(DQNConfig(hidden=(8,), history=1))
    target_before = _params(agent.target).clone()
    with torch.no_grad():
        for p in agent.online.parameters():
            p.add_(1.0)
    soft_update(agent.target, agent.online, 0.25)
    torch.testing.assert_close(_params(agent.target), target_before + 0.25)
    agent = DQNAgent(DQNConfig(hidden=(8,), tau=0.1, lr=1e-2, history=1))
    before = _params(agent.target).clone()
    agent.update(_batch())
    online = _params(agent.online)
    torch.testing.assert_close(_params(agent.target), 0.9 * before + 0.1 * online)


def test_epsilon_schedule():
    c = DQNConfig(observe_frames=1000, epsilon_decay_frames=10_000, epsilon_start=1.0, epsilon_end=0.1)
    assert epsilon_at(0, c) == 1.0 and epsilon_at(999, c) == 1.0
    assert epsilon_at(6000, c) == pytest.approx(0.55)
    assert epsilon_at(11_000, c) == pytest.approx(0.1) and epsilon_at(10**6, c) == pytest.approx(0.1)


def test_checkpoint_round_trip_weights_only(tmp_path):
    config = DQNConfig(hidden=(32, 16), seed=3, history=1, task_kwargs={"rangefinder_noise_m": 0.02})
    agent = DQNAgent(config)
    agent.update(_batch())
    path = agent.save(tmp_path / "ckpt.pt", frame=1234)
    payload = torch.load(path, weights_only=True)
    assert payload["frame"] == 1234 and payload["config"]["hidden"] == [32, 16]
    loaded = DQNAgent.load(path)
    assert loaded.config == config and loaded.updates == 1
    states = np.random.default_rng(0).random((5, 4), dtype=np.float32)
    np.testing.assert_array_equal(loaded.q_values(states), agent.q_values(states))
    torch.testing.assert_close(_params(loaded.target), _params(agent.target))


def test_hidden_sizes_configurable():
    for hidden in ((128, 128), (1024, 1024)):
        agent = DQNAgent(DQNConfig(hidden=hidden, history=1))
        assert agent.online.net[0].out_features == hidden[0]
        assert agent.q_values(np.zeros(4, dtype=np.float32)).shape == (1, 4)


def test_rule_steers_away_from_nearest_ray():
    assert rule_action(np.array([1.0, 1.0, 1.0, 0.5])) == 1  # all clear: straight
    assert rule_action(np.array([0.1, 0.8, 0.9, 0.5])) == 2  # obstacle left: right
    assert rule_action(np.array([0.9, 0.8, 0.1, 0.5])) == 0  # obstacle right: left
    assert rule_action(np.array([0.6, 0.1, 0.3, 0.5])) == 0  # ahead, more room left: left


def test_play_loads_a_checkpoint_with_its_action_set(tmp_path):
    from rc_testbed.dqn.play import load_policy

    actions = ActionConfig(forward_throttle=0.5, steer=0.7, reverse_throttle=-0.3)
    agent = DQNAgent(DQNConfig(hidden=(8,), history=1, actions=actions, task_kwargs={"n_obstacles": 1}))
    policy = load_policy(str(agent.save(tmp_path / "a.pt", frame=0)))
    states = np.random.default_rng(1).random((6, 4), dtype=np.float32)
    assert [policy(s) for s in states] == [agent.greedy(s) for s in states]
    assert policy.actions == actions and policy.task_kwargs == {"n_obstacles": 1}
    assert load_policy("rule") is rule_action


def test_rule_exploration_takes_the_rules_action_when_exploring():
    from rc_testbed.dqn.baselines import rule_action
    from rc_testbed.dqn.train import _exploratory_actions

    rng = np.random.default_rng(0)
    states = np.tile(np.array([0.1, 0.9, 0.9, 0.5], np.float32), (400, 1))  # obstacle on the left: rule says right
    assert rule_action(states[0]) == 2
    assert _exploratory_actions(states, DQNConfig(), rng) is None  # off: the agent's own uniform draws
    assert np.all(_exploratory_actions(states, DQNConfig(rule_exploration=1.0), rng) == 2)
    half = _exploratory_actions(states, DQNConfig(rule_exploration=0.5), rng)
    assert 0.55 < np.mean(half == 2) < 0.7  # half the rule's, plus a quarter of the uniform half
    agent = DQNAgent(DQNConfig(hidden=(8,), history=1))
    exploratory = np.full(400, 3)
    assert np.all(agent.act(states, 1.0, rng, exploratory) == 3)  # exploring: always the given action
    assert np.all(agent.act(states, 0.0, rng, exploratory) == agent.greedy(states[0]))
    with pytest.raises(ValueError, match="rule_exploration"):
        DQNConfig(rule_exploration=1.5)


def test_a_trained_agent_drives_with_the_network_its_config_names(tmp_path):
    from rc_testbed.dqn.agent import GreedyPolicy
    from rc_testbed.dqn.play import load_policy

    agent = DQNAgent(DQNConfig(hidden=(16,), history=1, seed=4))
    with torch.no_grad():  # make the two networks disagree, as after training
        for p in agent.target.parameters():
            p.add_(torch.randn_like(p))
    states = np.random.default_rng(2).random((40, 4), dtype=np.float32)
    online = agent.q_values(states, "online").argmax(axis=1)
    target = agent.q_values(states, "target").argmax(axis=1)
    assert (online != target).any(), "the networks agree: the test would not tell them apart"
    assert agent.config.greedy_network == "online"  # the default: the latest weights
    assert [GreedyPolicy(agent)(s) for s in states] == list(online)
    assert [GreedyPolicy(agent, "target")(s) for s in states] == list(target)
    averaged = dataclasses.replace(agent.config, greedy_network="target")
    path = str(agent.save(tmp_path / "a.pt", frame=0))
    assert [load_policy(path)(s) for s in states] == list(online)
    assert [load_policy(path, "target")(s) for s in states] == list(target)
    agent.config = averaged  # a run configured to drive with the averaged weights
    path = str(agent.save(tmp_path / "b.pt", frame=0))
    assert [load_policy(path)(s) for s in states] == list(target)
    assert [load_policy(path, "online")(s) for s in states] == list(online)
    # Exploring during training stays with the online network.
    np.testing.assert_array_equal(agent.act(states, 0.0, np.random.default_rng(0)), online)
    with pytest.raises(ValueError, match="greedy_network"):
        DQNConfig(greedy_network="average")
    with pytest.raises(ValueError, match="network"):
        GreedyPolicy(agent, "best")


def test_a_checkpoint_saved_before_greedy_network_drives_with_its_online_network(tmp_path):
    agent = DQNAgent(DQNConfig(hidden=(8,), history=1, greedy_network="target"))
    path = agent.save(tmp_path / "old.pt", frame=0)
    payload = torch.load(path, weights_only=True)
    del payload["config"]["greedy_network"]
    torch.save(payload, path)
    assert DQNAgent.load(path).config.greedy_network == "online"  # what it was scored with then

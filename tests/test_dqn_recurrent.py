"""The recurrent Q-network: n-step fields, episode windows, targets, memory, and a short run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from test_dqn_learning import short_config

from rc_testbed.dqn import DQNAgent, DQNConfig, RandomPolicy, score_policies, train
from rc_testbed.dqn.agent import GreedyPolicy
from rc_testbed.dqn.env import make_env, run_episode
from rc_testbed.dqn.recurrent import (
    EpisodeBuilder,
    EpisodeReplay,
    RecurrentQNetwork,
    nstep_fields,
    sequence_targets,
)
from rc_testbed.dqn.replay import NStepWindows

GAMMA = 0.9


@pytest.mark.parametrize("terminal", [True, False])
@pytest.mark.parametrize("length", [1, 2, 7])
def test_nstep_fields_match_the_mlps_nstep_windows(terminal, length):
    rng = np.random.default_rng(length)
    rewards = rng.normal(size=length)
    windows = NStepWindows(1, 3, GAMMA)
    expected = []
    for t, r in enumerate(rewards):
        ended = t == length - 1
        expected += windows.add(0, t, 0, r, t + 1, float(terminal and ended), ended)
    returns, dones, steps = nstep_fields(rewards, terminal, 3, GAMMA)
    assert [e[0] for e in expected] == list(range(length))  # one transition per decision, in order
    np.testing.assert_allclose(returns, [e[2] for e in expected], rtol=1e-6)
    np.testing.assert_array_equal(steps, [e[5] for e in expected])
    np.testing.assert_array_equal(steps + np.arange(length), [e[3] for e in expected])  # bootstrap state index
    np.testing.assert_array_equal(dones, [e[4] for e in expected])


def _replay_with_episodes(lengths, state_dim=2, capacity=10_000):
    replay = EpisodeReplay(capacity, state_dim, 3, GAMMA)
    episodes = []
    for k, length in enumerate(lengths):
        # State j of episode k is (k, j): a window's contents say where they came from.
        states = np.stack([np.full(length + 1, k), np.arange(length + 1)], axis=1).astype(float)
        actions = np.arange(length) % 4
        replay.add_episode(states, actions, np.ones(length), terminal=k % 2 == 0)
        episodes.append(states)
    return replay, episodes


def test_episode_windows_hold_consecutive_states_of_one_episode_and_their_bootstraps():
    replay, episodes = _replay_with_episodes([3, 40, 9, 25])
    batch = replay.sample(200, length=6, burn_in=4, rng=np.random.default_rng(0))
    assert batch["states"].shape == (200, 4 + 6 + 3, 2)
    for b in range(200):
        mask = batch["mask"][b]
        k = int(batch["states"][b, 0, 0])
        start = int(batch["states"][b, 0, 1])
        positions = np.flatnonzero(mask)
        first = start + positions[0]  # the episode's decision that takes the first loss
        assert positions[0] == min(4, first)  # burn_in decisions before it, fewer at the episode's start
        assert len(positions) == min(6, len(episodes[k]) - 1 - first) and np.all(np.diff(positions) == 1)
        for j in positions:
            np.testing.assert_array_equal(batch["states"][b, j], episodes[k][start + j])
            boot = batch["boot"][b, j]
            assert boot - j == batch["steps"][b, j] <= 3
            np.testing.assert_array_equal(batch["states"][b, boot], episodes[k][start + boot])
            assert batch["actions"][b, j] == (start + j) % 4
            ends_here = start + boot == len(episodes[k]) - 1
            assert batch["dones"][b, j] == float(ends_here and k % 2 == 0)


def test_episode_replay_drops_the_oldest_episodes_past_capacity():
    replay, _ = _replay_with_episodes([30, 30, 30], capacity=70)
    assert len(replay) == 60 and len(replay.episodes) == 2
    batch = replay.sample(50, 4, 2, np.random.default_rng(1))
    assert set(batch["states"][:, 0, 0].astype(int)) == {1, 2}  # episode 0 is gone
    with pytest.raises(ValueError, match="T \\+ 1 states"):
        replay.add_episode(np.zeros((3, 2)), [0, 1, 2], [0.0, 0.0, 0.0], False)


def test_sequence_targets_bootstrap_from_the_online_choice_valued_by_the_target():
    target_q = torch.tensor([[[1.0, 5.0], [2.0, 0.0], [7.0, 3.0]]])  # (B=1, W=3, A=2)
    online_q = torch.tensor([[[0.0, 0.0], [0.0, 9.0], [9.0, 0.0]]])
    batch = {
        "boot": torch.tensor([[1, 2, 2]]),
        "returns": torch.tensor([[1.0, 2.0, 3.0]]),
        "steps": torch.tensor([[1.0, 1.0, 1.0]]),
        "dones": torch.tensor([[0.0, 0.0, 1.0]]),
    }
    out = sequence_targets(target_q, online_q, batch, 0.5)
    # Decision 0 bootstraps at 1: online picks action 1, target values it 0.0; decision 1 at 2: action 0, 7.0.
    np.testing.assert_allclose(out.numpy(), [[1.0 + 0.5 * 0.0, 2.0 + 0.5 * 7.0, 3.0]])
    plain = sequence_targets(target_q, None, batch, 0.5)  # without double DQN: the target's own max
    np.testing.assert_allclose(plain.numpy(), [[1.0 + 0.5 * 2.0, 2.0 + 0.5 * 7.0, 3.0]])


def test_acting_step_by_step_with_memory_equals_the_network_over_the_sequence():
    torch.manual_seed(0)
    net = RecurrentQNetwork(5, 4, hidden=(16, 8), recurrent=6)
    states = torch.randn(3, 7, 5)
    whole, _ = net(states)
    memory = torch.zeros(1, 3, 6)
    for t in range(7):
        q, memory = net(states[:, t : t + 1], memory)
        torch.testing.assert_close(q[:, 0], whole[:, t])
    # And the memory matters: what came first changes the values later on.
    changed = states.clone()
    changed[:, 0] += 1.0
    assert not torch.allclose(net(changed)[0][:, 6], whole[:, 6])


def test_the_episode_builder_hands_over_each_finished_episode():
    builder = EpisodeBuilder(np.zeros((2, 3)))
    assert builder.add(0, 1, 0.5, np.ones(3), ended=False, terminal=False) is None
    states, actions, rewards, terminal = builder.add(0, 2, 1.5, 2 * np.ones(3), True, True, 9 * np.ones(3))
    np.testing.assert_array_equal(states[:, 0], [0, 1, 2])
    assert list(actions) == [1, 2] and list(rewards) == [0.5, 1.5] and terminal
    assert builder.states[0][0][0] == 9 and builder.actions[0] == []  # the next episode starts there
    assert builder.states[1][0][0] == 0  # copy 1 is untouched


def test_recurrent_config_is_checked_and_old_checkpoints_stay_feed_forward():
    with pytest.raises(ValueError, match="without mirror"):
        DQNConfig(recurrent=32, mirror=True, demo_frames=0)
    with pytest.raises(ValueError, match="recurrent >= 0"):
        DQNConfig(recurrent=-1, demo_frames=0)
    legacy = {k: v for k, v in DQNConfig().to_dict().items() if k != "recurrent"}
    assert DQNConfig.from_dict(legacy).recurrent == 0


@pytest.mark.slow
def test_a_short_recurrent_run_saves_a_recurrent_agent_that_beats_random(tmp_path):
    # The feed-forward learning test's short run, with a small GRU.
    config = dataclasses.replace(short_config(), recurrent=32, sequences_per_batch=8, demo_frames=0)
    summary = train(config, tmp_path)
    assert summary["updates"] > 0
    agent = DQNAgent.load(tmp_path / "final.pt")
    assert isinstance(agent.online, RecurrentQNetwork) and agent.config == config
    policy = GreedyPolicy(agent)
    env = make_env(0, {**config.task_kwargs, "time_limit_s": 6.0})
    first, second = (run_episode(env, policy, 77) for _ in range(2))
    env.close()
    assert dataclasses.asdict(first) == dataclasses.asdict(second)  # each episode starts from an empty memory
    scores = score_policies(
        {"dqn": policy, "random": RandomPolicy()}, range(500, 508), task_kwargs=config.task_kwargs, time_limit_s=10.0
    )
    dqn, rnd = scores["dqn"].distances, scores["random"].distances
    assert np.median(dqn) > 1.5 * np.median(rnd), (dqn, rnd)

"""Learning from the hand rule's demonstrations (DQfD): the margin loss, the rule's transitions, mixed batches, training."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from rc_testbed.dqn import DQNAgent, DQNConfig, demonstrations
from rc_testbed.dqn.demonstrations import DEMO_STREAM, collect_demonstrations, large_margin_loss, mixed_batch
from rc_testbed.dqn.env import VecArena, state_dim
from rc_testbed.dqn.replay import ReplayBuffer
from rc_testbed.dqn.rule import rule_action
from rc_testbed.dqn.train import train

TASK = {"n_obstacles": 1, "other_car": False, "time_limit_s": 4.0}


def _demos(frames: int = 400, action_repeat: int = 2, n_step: int = 3, demonstrator: str = "rule", task=TASK):
    arena = VecArena(2, 0, task, history=3, action_repeat=action_repeat, stream=DEMO_STREAM)
    return collect_demonstrations(arena, frames, n_step, 0.99**action_repeat, demonstrator)


def test_the_margin_loss_is_zero_only_where_the_experts_action_leads_by_the_margin():
    q = torch.tensor([[2.0, 1.0, 1.2, 0.0], [1.0, 1.5, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    expert = torch.tensor([0, 0, 3])
    # Row 0: the expert leads by 0.8 (exactly the margin) -> 0. Row 1: 1.5 + 0.8 - 1.0 = 1.3. Row 2: 0.8.
    per_row = [0.0, 1.3, 0.8]
    assert float(large_margin_loss(q, expert, 0.8)) == pytest.approx(np.mean(per_row))
    assert float(large_margin_loss(q[:1], expert[:1], 0.8)) == 0.0
    q.requires_grad_(True)
    large_margin_loss(q[1:2], expert[1:2], 0.8).backward()
    assert q.grad is not None
    # Descending the loss raises the expert's value and lowers the best other action's.
    assert q.grad[1, 0] < 0 and q.grad[1, 1] > 0 and q.grad[1, 2] == 0 and q.grad[1, 3] == 0


def test_the_demonstrations_are_the_rules_own_decisions_in_arenas_apart_from_the_agents():
    buffer, episodes = _demos()
    assert len(buffer) > 0 and episodes, "400 frames of 4 s episodes end some episodes"
    stored = buffer.states[: len(buffer)]
    np.testing.assert_array_equal(buffer.actions[: len(buffer)], [rule_action(s) for s in stored])
    assert len(set(buffer.actions[: len(buffer)])) >= 2, "the rule never turned: the test would not tell"
    assert buffer.steps[: len(buffer)].max() == 3  # n-step windows, as the agent's
    # The demonstrator's copies meet other episodes than the agent's copies of the same seed.
    agent_arena = VecArena(2, 0, TASK, history=3)
    try:
        agent_first = agent_arena.reset()
    finally:
        agent_arena.close()
    again, _ = _demos()
    np.testing.assert_array_equal(again.states[: len(again)], stored)  # reproducible
    assert not np.array_equal(stored[:2], agent_first)


def test_the_planners_demonstrations_are_its_own_choices_on_the_agents_states(monkeypatch):
    chosen: dict[bytes, int] = {}

    class RecordingPlanner(demonstrations.PrivilegedPlanner):
        def __call__(self, state) -> int:
            action = super().__call__(state)
            chosen[np.asarray(state, dtype=np.float32).tobytes()] = action
            return action

    monkeypatch.setattr(demonstrations, "PrivilegedPlanner", RecordingPlanner)
    crowded = {**TASK, "n_obstacles": 3}
    buffer, _ = _demos(frames=300, demonstrator="planner", task=crowded)
    stored, actions = buffer.states[: len(buffer)], buffer.actions[: len(buffer)]
    # Every stored transition is a state the planner was shown (the agent's rays, not the arena's
    # truth) with the action the planner chose on it.
    assert [chosen[s.tobytes()] for s in stored] == actions.tolist()
    assert any(a != rule_action(s) for s, a in zip(stored, actions)), "the planner acted as the rule: no test"
    with pytest.raises(ValueError, match="demonstrator must be one of"):
        _demos(frames=10, demonstrator="teacher")


def test_a_mixed_batch_takes_its_share_of_demonstrations_and_flags_them():
    rng = np.random.default_rng(0)
    dim = state_dim(1)
    demos, own = ReplayBuffer(10, dim), ReplayBuffer(10, dim)
    demos.add(np.ones((5, dim)), np.zeros(5), np.ones(5), np.ones((5, dim)), np.zeros(5))
    own.add(np.zeros((5, dim)), np.full(5, 2), np.zeros(5), np.zeros((5, dim)), np.zeros(5))
    batch = mixed_batch(own, demos, 8, 0.25, rng)
    assert batch["demo"].tolist() == [True, True] + [False] * 6
    np.testing.assert_array_equal(batch["states"][batch["demo"]], 1.0)
    np.testing.assert_array_equal(batch["actions"][~batch["demo"]], 2)
    only = mixed_batch(None, demos, 8, 0.25, rng)  # pre-training: demonstrations alone
    assert only["demo"].all() and only["states"].shape == (8, dim)


def test_demonstration_settings_are_checked_and_old_runs_load_without_them():
    with pytest.raises(ValueError, match="mirror"):
        DQNConfig(demo_frames=100, mirror=True)
    with pytest.raises(ValueError, match="demo_frames=0"):
        DQNConfig(recurrent=16)
    assert DQNConfig(recurrent=16, demo_frames=0).pretrain_updates == 2_000  # without demonstrations: unused
    with pytest.raises(ValueError, match="demonstrator must be one of"):
        DQNConfig(demonstrator="human")
    with pytest.raises(ValueError, match="demo_ratio"):
        DQNConfig(demo_frames=100, demo_ratio=1.0)
    new_fields = ("demo_frames", "pretrain_updates", "demonstrator")
    legacy = {k: v for k, v in DQNConfig(demonstrator="planner").to_dict().items() if k not in new_fields}
    old = DQNConfig.from_dict(legacy)
    assert old.demo_frames == 0 and old.pretrain_updates == 0 and old.demonstrator == "rule"


def _rule_lead(agent: DQNAgent, states: np.ndarray) -> tuple[float, np.ndarray]:
    """(share of states whose greedy action is the rule's, how far the rule's action leads the best other)."""
    q = agent.q_values(states)
    rows, rule = np.arange(len(states)), np.array([rule_action(s) for s in states])
    others = q.copy()
    others[rows, rule] = -np.inf
    return float(np.mean(q.argmax(axis=1) == rule)), q[rows, rule] - others.max(axis=1)


def test_pretraining_on_demonstrations_makes_the_greedy_policy_the_rules():
    buffer, _ = _demos(frames=800)
    states = buffer.states[: len(buffer)]
    leads = {}
    for weight in (1.0, 0.0):
        rng = np.random.default_rng(0)
        config = DQNConfig(hidden=(32,), history=3, action_repeat=2, margin_weight=weight, lr=1e-3, lr_end=None)
        agent = DQNAgent(config)
        for _ in range(300):
            agent.update(mixed_batch(None, buffer, 64, 1.0, rng))
        agreement, lead = _rule_lead(agent, states)
        leads[weight] = float(np.mean(lead >= config.margin / 2))
        if weight:
            assert agreement >= 0.9
    # The margin loss is what holds the rule's action clear of the others (TD alone moves only the
    # demonstrated action's value, and the others only through the shared weights).
    assert leads[1.0] >= 0.8 and leads[0.0] <= 0.6, leads


def test_training_with_demonstrations_logs_them_and_starts_from_the_rule(tmp_path):
    config = DQNConfig(
        frames=200,
        observe_frames=100,
        n_envs=2,
        hidden=(32,),
        action_repeat=2,
        demo_frames=400,
        pretrain_updates=250,
        lr=1e-3,
        checkpoint_every=10_000,
        eval_every=10_000,
        loss_window=50,
        task_kwargs=TASK,
    )
    summary = train(config, tmp_path / "run", log=lambda *_: None)
    assert summary["demo_transitions"] > 0 and summary["demo_episodes"] >= 1
    saved = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert saved["demo_transitions"] == summary["demo_transitions"]
    rows = (tmp_path / "run" / "loss.csv").read_text().splitlines()[1:]
    assert sum(row.startswith("0,") for row in rows) == 250 // 50  # the pre-training updates, at frame 0
    agent = DQNAgent.load(tmp_path / "run" / "final.pt")
    assert agent.config.demo_frames == 400 and agent.updates >= 250


def test_the_demonstration_buffer_keeps_every_decision():
    buffer, episodes = _demos(frames=300, action_repeat=1, n_step=1)
    # With one control step per decision and 1-step transitions, every frame driven is one stored transition.
    assert len(buffer) < buffer.capacity and buffer.cursor == len(buffer)
    assert len(buffer) >= 300 and sum(e.steps for e in episodes) <= len(buffer)

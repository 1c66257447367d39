"""A short DQN run beats the random policy on a fixed set of episode seeds."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rc_testbed.dqn import DQNAgent, DQNConfig, RandomPolicy, score_policies, train
from rc_testbed.dqn.agent import GreedyPolicy

# Walls only: the part of the problem a few thousand frames can learn.
TASK = {"n_obstacles": 0, "other_car": False}


def short_config(seed: int = 0) -> DQNConfig:
    return DQNConfig(
        frames=8000,  # 500 decisions of 4 copies, each held for 4 control steps
        action_repeat=4,
        demo_frames=2000,  # the rule's demonstrations, as by default, on a smaller scale
        pretrain_updates=200,
        observe_frames=500,
        n_envs=4,
        frames_per_update=1,  # with 4 copies: 4 updates per decision, 2,000 in all
        hidden=(64, 64),
        lr=1e-3,
        target_update_every=200,
        epsilon_decay_frames=4000,
        eval_every=4000,
        eval_episodes=2,
        eval_time_limit_s=8.0,
        checkpoint_every=4000,
        loss_window=100,
        seed=seed,
        task_kwargs=TASK,
    )


@pytest.mark.slow
def test_short_training_beats_random(tmp_path):
    summary = train(short_config(), tmp_path)
    for name in (
        "config.json",
        "loss.csv",
        "episodes.csv",
        "eval.csv",
        "final.pt",
        "ckpt_004000.pt",
        "loss.png",
        "distance.png",
        "eval.png",
    ):
        assert (tmp_path / name).exists(), name
    assert json.loads((tmp_path / "config.json").read_text())["hidden"] == [64, 64]
    config = short_config()
    # Training stops at the first step that reaches `frames`; a step adds up to n_envs x action_repeat.
    assert 8000 <= summary["frames"] < 8000 + config.n_envs * config.action_repeat
    agent = DQNAgent.load(tmp_path / "final.pt")
    policies = {"dqn": GreedyPolicy(agent), "random": RandomPolicy()}  # GreedyPolicy: with its state history
    scores = score_policies(policies, range(500, 508), task_kwargs=TASK, time_limit_s=10.0)
    dqn, rnd = scores["dqn"].distances, scores["random"].distances
    # Random jitters into a wall after ~5 m; a learnt policy drives on (a wide margin, so not flaky).
    assert np.median(dqn) > 1.5 * np.median(rnd), (dqn, rnd)

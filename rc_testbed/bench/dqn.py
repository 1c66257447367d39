"""Speed of the DQN pieces: arena frames/s (one copy vs a batch of 4), gradient updates/s, and
the projected wall time of the default 100,000-frame training run.

The single-copy rate is the baseline for the batched one, measured in the same run.
"""

from __future__ import annotations

import time

import numpy as np

from rc_testbed.bench import Figure
from rc_testbed.suite.base import CONTROL_TIMESTEP_S


def _frames_per_s(n_envs: int, frames: int) -> float:
    from rc_testbed.dqn.env import VecArena

    envs = VecArena(n_envs, seed=0)
    rng = np.random.default_rng(0)
    try:
        envs.reset()
        steps = max(1, frames // n_envs)
        start = time.perf_counter()
        for _ in range(steps):
            envs.step(rng.integers(0, 3, size=n_envs))
        return steps * n_envs / (time.perf_counter() - start)
    finally:
        envs.close()


def _updates_per_s(updates: int) -> float:
    import torch

    from rc_testbed.dqn.agent import DQNAgent, DQNConfig
    from rc_testbed.dqn.env import STATE_DIM
    from rc_testbed.dqn.replay import ReplayBuffer

    torch.set_num_threads(1)  # as train() does
    config = DQNConfig()
    agent = DQNAgent(config)
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(10_000, STATE_DIM)
    n = 5_000
    buffer.add(
        rng.random((n, STATE_DIM), dtype=np.float32),
        rng.integers(0, 4, n),
        rng.random(n, dtype=np.float32),
        rng.random((n, STATE_DIM), dtype=np.float32),
        np.zeros(n, dtype=np.float32),
    )
    start = time.perf_counter()
    for _ in range(updates):
        agent.update(buffer.sample(config.batch_size, rng))
    return updates / (time.perf_counter() - start)


def run(quick: bool = False) -> list[Figure]:
    frames = 400 if quick else 2000
    single = _frames_per_s(1, frames)
    batched = _frames_per_s(4, frames)
    updates = _updates_per_s(200 if quick else 1000)
    # Default run: 100k frames, one update per frame after 1,000 observed frames, plus evaluations.
    projected_min = (100_000 / batched + 99_000 / updates) / 60
    return [
        Figure(
            "dqn.arena_frames_per_s",
            single,
            "frames/s",
            f"one copy, no rendering; RTF {single * CONTROL_TIMESTEP_S:.0f}x",
        ),
        Figure("dqn.arena_frames_per_s_4_envs", batched, "frames/s", f"VecArena(4); {batched / single:.2f}x one copy"),
        Figure("dqn.updates_per_s", updates, "updates/s", "256x256 MLP, batch 64, one thread"),
        Figure("dqn.projected_100k_frames_min", projected_min, "min", "env + updates, no evaluation"),
    ]

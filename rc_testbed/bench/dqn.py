"""Speed of the DQN pieces: arena frames/s (one copy vs the default batch), gradient updates/s, and
the projected wall time of the default training run.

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
    from rc_testbed.dqn.env import state_dim
    from rc_testbed.dqn.replay import ReplayBuffer

    torch.set_num_threads(1)  # as train() does
    config = DQNConfig()
    agent = DQNAgent(config)
    rng = np.random.default_rng(0)
    dim = state_dim(config.history)
    buffer = ReplayBuffer(10_000, dim)
    n = 5_000
    buffer.add(
        rng.random((n, dim), dtype=np.float32),
        rng.integers(0, 4, n),
        rng.random(n, dtype=np.float32),
        rng.random((n, dim), dtype=np.float32),
        np.zeros(n, dtype=np.float32),
        np.full(n, config.n_step, dtype=np.float32),
    )
    start = time.perf_counter()
    for _ in range(updates):
        agent.update(buffer.sample(config.batch_size, rng))
    return updates / (time.perf_counter() - start)


def run(quick: bool = False) -> list[Figure]:
    from rc_testbed.dqn.agent import DQNConfig

    config = DQNConfig()
    frames = 400 if quick else 2000
    single = _frames_per_s(1, frames)
    batched = _frames_per_s(config.n_envs, frames)
    updates = _updates_per_s(200 if quick else 1000)
    # The default run; after the observed ones, an update per frames_per_update copy-decisions
    # (each decision is action_repeat frames); no evaluations.
    # The rule's demonstrations are driven first, and the pre-training updates learn from them alone.
    n_updates = (config.frames - config.observe_frames) / (config.frames_per_update * config.action_repeat)
    n_updates += config.pretrain_updates
    projected_min = ((config.frames + config.demo_frames) / batched + n_updates / updates) / 60
    return [
        Figure(
            "dqn.arena_frames_per_s",
            single,
            "frames/s",
            f"one copy, no rendering; RTF {single * CONTROL_TIMESTEP_S:.0f}x",
        ),
        Figure(
            "dqn.arena_frames_per_s_batch",
            batched,
            "frames/s",
            f"VecArena({config.n_envs}); {batched / single:.2f}x one copy",
        ),
        Figure(
            "dqn.updates_per_s",
            updates,
            "updates/s",
            f"{'x'.join(map(str, config.hidden))} MLP, batch {config.batch_size}, {config.n_step}-step, one thread",
        ),
        Figure(
            "dqn.projected_run_min",
            projected_min,
            "min",
            f"the default run of {config.frames:,} frames: env + updates, no evaluation; with the rule's {config.demo_frames:,} demonstration frames and "
            f"{config.pretrain_updates:,} updates on them",
        ),
    ]

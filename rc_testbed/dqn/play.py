"""Watch a policy drive: seeded episodes, printed distances, an optional overhead or chase video."""

from __future__ import annotations

import mujoco
import numpy as np

from rc_testbed.dqn.agent import DQNAgent, GreedyPolicy
from rc_testbed.dqn.baselines import RandomPolicy, rule_action
from rc_testbed.dqn.env import EpisodeResult, make_env, run_episode
from rc_testbed.suite.arena import OVERHEAD_CAMERA


def load_policy(spec: str, network: str | None = None):
    """A policy from a checkpoint path, or the baselines 'rule' / 'random'. Returns (state) -> action.

    `network` ("target" or "online") picks which of a checkpoint's networks drives (default: the
    one its config names); the baselines ignore it.
    """

    if spec == "rule":
        return rule_action
    if spec == "random":
        return RandomPolicy()

    return AgentPolicy(DQNAgent.load(spec), network)


AgentPolicy = GreedyPolicy  # the name this module used before agent.py owned it


def play(
    policy,
    episodes: int = 3,
    seed: int = 20_000,
    video: str | None = None,
    camera: str = "overhead",
    size: int = 320,
    time_limit_s: float = 30.0,
    fps: int = 25,
    task_kwargs: dict | None = None,
) -> list[EpisodeResult]:
    """Run `episodes` greedy episodes from seeds seed, seed+1, ...; write an mp4 when `video` is given.

    The arena is `task_kwargs`, or by default the one a trained policy was trained in.
    """
    arena = task_kwargs if task_kwargs is not None else getattr(policy, "task_kwargs", {})
    task_kwargs = {**arena, "time_limit_s": time_limit_s}
    env = make_env(0, task_kwargs)
    physics = env.physics
    renderer = writer = None
    if video:
        import imageio.v2 as imageio  # noqa: PLC0415 - imageio (and its ffmpeg) only when a video is written

        renderer = mujoco.Renderer(physics.model.ptr, size, size)
        camera_name = OVERHEAD_CAMERA if camera == "overhead" else physics.fleet.handles[0].chase_camera
        option = mujoco.MjvOption()
        option.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = True  # draw the three rays
        writer = imageio.get_writer(video, fps=fps, macro_block_size=1)

    def record(env) -> None:
        assert renderer is not None and writer is not None  # recording runs only when a video is written
        renderer.update_scene(physics.data.ptr, camera=camera_name, scene_option=option)
        writer.append_data(renderer.render())

    results = []
    try:
        for k in range(episodes):
            results.append(run_episode(env, policy, seed + k, on_step=record if video else None))
            if writer is not None:  # a half-second black gap between episodes
                for _ in range(fps // 2):
                    writer.append_data(np.zeros((size, size, 3), dtype=np.uint8))
    finally:
        if writer is not None:
            writer.close()
        if renderer is not None:
            renderer.close()
        env.close()
    return results

"""Environment speed of the suite: control steps/s with pixels off and on, expert collection, closed loop.

Every figure is in control steps (40 ms of sim time, 25 Hz); `real_time_factor`
is sim time / wall time, so 1.0 is what the paper's car needs. The render-free
lane-keep rate is the baseline for the pixel figures, measured in the same run.
"""

from __future__ import annotations

import time

import numpy as np

from rc_testbed.bench import Figure
from rc_testbed.suite.base import CONTROL_TIMESTEP_S as CONTROL_DT_S


def _env_rate(task_kwargs: dict, steps: int, task: str = "lane_keep") -> float:
    from rc_testbed import suite

    env = suite.load("track", task, task_kwargs={"random": 0, "time_limit_s": 1e6, **task_kwargs})
    try:
        env.reset()
        action = np.array([0.0, 0.5])
        env.step(action)  # first render allocates GL buffers
        start = time.perf_counter()
        for _ in range(steps):
            env.step(action)
        return steps / (time.perf_counter() - start)
    finally:
        env.close()


def _closed_loop_rate(steps: int, preset_name: str) -> tuple[float, float]:
    """An untrained 3D-CNN driving overtake_straight (other car scripted): (steps/s, policy ms p50).

    preset_name: "default" (the 160 px fisheye resized to 80 px) or "paper" (160 px input).
    """
    from rc_testbed import suite
    from rc_testbed.deploy.loop import run_episode, timing_summary
    from rc_testbed.deploy.policies import CheckpointPolicy
    from rc_testbed.policy.config import preset
    from rc_testbed.policy.inference import DrivingPolicy
    from rc_testbed.policy.models import build

    # Weights do not change the cost of a forward pass, so no checkpoint is needed.
    policy = CheckpointPolicy(DrivingPolicy(build(preset("cnn3d", preset_name))), f"cnn3d-{preset_name}:untrained")
    # An untrained net may crash early; the rate is per control step either way (both cars simulated).
    env = suite.load(
        "track",
        "overtake_straight",
        task_kwargs={"random": 0, "pixels": True, "time_limit_s": 1e6, "end_on_overtake": False},
    )
    try:
        trace = run_episode(env, policy, max_steps=steps)
    finally:
        env.close()
    timing = timing_summary([trace])
    return timing["control_rate_wall_hz"], timing["policy_latency_ms"]["p50"]


def _collection_rate(seconds: float) -> tuple[float, float]:
    """One recorded two-car overtaking episode (physics, 2 fisheyes, experts): (frames/s, RTF)."""
    from rc_testbed.collect.episode import CollectConfig, record_episode
    from rc_testbed.collect.plan import get_plan

    config = CollectConfig(episode_seconds=seconds)
    item = next(i for i in get_plan("paper") if i.kind == "overtake")
    start = time.perf_counter()
    cars, state, _ = record_episode(item, 0, config)
    wall = time.perf_counter() - start
    frames = len(cars) * len(state["time_s"])
    return frames / wall, seconds / wall


def run(quick: bool = False) -> list[Figure]:
    steps = 50 if quick else 250
    blind = _env_rate({}, steps * 4)
    # The vehicle interface's cost: the default (paper) chain against none, same run, two cars
    # (the other car parked, commands held: the split control steps are all the difference).
    two_ideal = _env_rate({"interface": "ideal", "end_on_overtake": False}, steps * 4, "overtake_straight")
    two_paper = _env_rate({"end_on_overtake": False}, steps * 4, "overtake_straight")
    pixels = _env_rate({"pixels": True}, steps)
    loop_rate, policy_ms = _closed_loop_rate(steps, "default")
    paper_rate, paper_ms = _closed_loop_rate(steps // 2, "paper")
    figures = [
        Figure("suite.lane_keep_steps_per_s", blind, "steps/s", f"no pixels; RTF {blind * CONTROL_DT_S:.1f}x"),
        Figure(
            "suite.two_cars_paper_interface_steps_per_s",
            two_paper,
            "steps/s",
            f"overtake_straight, no pixels, paper vehicle interface; {two_paper / two_ideal:.3f} of the "
            f"ideal interface's {two_ideal:.0f} steps/s (same run)",
        ),
        Figure(
            "suite.lane_keep_pixels_steps_per_s",
            pixels,
            "steps/s",
            f"160 px fisheye; RTF {pixels * CONTROL_DT_S:.2f}x; {pixels / blind:.3f} of no-pixels (same run)",
        ),
        Figure(
            "suite.closed_loop_cnn3d_steps_per_s",
            loop_rate,
            "steps/s",
            f"default 3D-CNN (80 px input), act {policy_ms:.1f} ms p50; RTF {loop_rate * CONTROL_DT_S:.2f}x (needs 1.0)",
        ),
        Figure(
            "suite.closed_loop_cnn3d_paper_steps_per_s",
            paper_rate,
            "steps/s",
            f"paper 3D-CNN (160 px input), act {paper_ms:.1f} ms p50; RTF {paper_rate * CONTROL_DT_S:.2f}x (needs 1.0)",
        ),
    ]
    frames_per_s, rtf = _collection_rate(4.0 if quick else 12.0)
    figures.append(
        Figure(
            "collect.overtake_frames_per_s", frames_per_s, "frames/s", f"2 cars recorded, one worker; RTF {rtf:.2f}x"
        )
    )
    return figures

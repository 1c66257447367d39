"""The closed loop: every 40 ms of sim time, observe, run the policy, command; physics between.

The 25 Hz rate is the suite's control step, so it holds exactly in sim time;
the wall-clock rate depends on the machine and is reported. With
`realtime=True` the loop sleeps so sim time never runs ahead of wall time, as
on the car; otherwise it runs as fast as it can. The delay from the frame to the
wheels is the task's vehicle interface (`interface`, `latency_s`; world/interface.py).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Trace:
    """What one closed-loop episode did, per control step (SI units)."""

    time_s: list = field(default_factory=list)
    poses: list = field(default_factory=list)  # (n_cars, 3): x, y, yaw of every car
    speed_mps: list = field(default_factory=list)  # ego
    lateral_m: list = field(default_factory=list)  # ego, from the centre line
    progress_m: list = field(default_factory=list)  # ego, signed, since the start
    commands: list = field(default_factory=list)  # ego (steering, throttle) as applied
    policy_ms: list = field(default_factory=list)  # wall time of policy.act
    step_ms: list = field(default_factory=list)  # wall time of env.step (physics + render)
    frames: list = field(default_factory=list)  # optional (fisheye, chase) images for a video
    status: str = "running"
    wall_s: float = 0.0

    def as_arrays(self) -> dict:
        return {k: np.asarray(v) for k, v in self.__dict__.items() if isinstance(v, list) and k != "frames"}


def run_episode(env, policy, realtime: bool = False, video=None, max_steps: int | None = None) -> Trace:
    """Drive one episode of `env` (single-agent suite environment) with `policy`.

    video: optional callable(env, observation) -> image, called every step to collect frames.
    """
    trace = Trace()
    policy.reset()
    timestep = env.reset()
    start = time.perf_counter()
    steps = 0
    while True:
        physics = env.physics
        states = physics.car_states()
        trace.time_s.append(float(physics.data.time))
        trace.poses.append([[s.x_m, s.y_m, s.yaw_rad] for s in states])
        trace.speed_mps.append(states[0].speed_mps)
        trace.lateral_m.append(states[0].lateral_m)
        trace.progress_m.append(float(env.task.progress_m[0]))
        if video is not None:
            trace.frames.append(video(env, timestep.observation))
        if timestep.last() or (max_steps is not None and steps >= max_steps):
            break
        tick = time.perf_counter()
        command = policy.act(timestep.observation, physics)
        trace.policy_ms.append(1000 * (time.perf_counter() - tick))
        tick = time.perf_counter()
        timestep = env.step(np.asarray(command, dtype=np.float64))
        trace.step_ms.append(1000 * (time.perf_counter() - tick))
        trace.commands.append(env.task.applied_commands[0].copy())
        steps += 1
        if realtime:
            ahead = physics.data.time - (time.perf_counter() - start)
            if ahead > 0:
                time.sleep(ahead)
    trace.wall_s = time.perf_counter() - start
    trace.status = env.task.status
    return trace


def timing_summary(traces: list[Trace]) -> dict:
    """Achieved control rate and latency percentiles over episodes (ms)."""
    policy = np.concatenate([np.asarray(t.policy_ms) for t in traces]) if traces else np.zeros(0)
    step = np.concatenate([np.asarray(t.step_ms) for t in traces]) if traces else np.zeros(0)
    loop = policy + step
    sim_s = sum((t.time_s[-1] - t.time_s[0]) for t in traces if t.time_s)
    wall_s = sum(t.wall_s for t in traces)
    steps = len(loop)

    def pct(values, q):
        return float(np.percentile(values, q)) if len(values) else 0.0

    return {
        "control_rate_sim_hz": steps / sim_s if sim_s else 0.0,
        "control_rate_wall_hz": steps / wall_s if wall_s else 0.0,
        "real_time_factor": sim_s / wall_s if wall_s else 0.0,
        "policy_latency_ms": {"p50": pct(policy, 50), "p90": pct(policy, 90), "p99": pct(policy, 99)},
        "loop_latency_ms": {"p50": pct(loop, 50), "p90": pct(loop, 90), "p99": pct(loop, 99)},
    }

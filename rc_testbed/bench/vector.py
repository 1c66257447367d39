"""Vector environments: fisheye steps/s of a 2-env vector env against one env, and a sync one.

Every env runs lane_keep with the 160 px fisheye. A figure counts env steps: one
sub-environment advancing one 40 ms control step, so a vector step of 2 envs is 2.
`gymnasium.make_vec(id, 2)` (the ids' vector entry point) steps sub-environment 0 in
this process and sub-environment 1 in a spawned worker (`InlineAsyncVectorEnv`),
whose processes poll for each other's messages before they block (`spin_s`);
the same env with blocking waits (`spin_s=0`), Gymnasium's own `AsyncVectorEnv`
(`inline=False`, two workers) and a sync env (both envs in this one) are timed
beside it. The issue's target for the
vector env against one env on 2 cores is 1.7x.

What parallel workers can buy is bounded by the machine, so the run also measures
that bound: two independent processes, each stepping its own env with no messages
between them, timed over the same window ("free pair"). vector / free pair is the
vector env's own efficiency; free pair / one env is how far two renders on this
machine scale at all (memory bandwidth and shared cores decide it, not Gymnasium).
What each vector env costs by itself is timed on envs that return the same
observations and info at no cost: that much of every step is serial.

Everything is timed in alternating rounds, since a shared machine drifts; figures
are medians and the notes give the spread. The speedup's note also says how many
cores other processes used meanwhile (Linux: /proc/stat less this run's processes).
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import statistics
import time

import gymnasium
import numpy as np

from rc_testbed.bench import Figure
from rc_testbed.suite.inline_vector import InlineAsyncVectorEnv

TASK = "rc_testbed/LaneKeep-v1"
# Long episodes, so the rate is of steps: a car that leaves the track resets, in every env alike.
TASK_KWARGS = {"pixels": True, "time_limit_s": 1e6}
ACTION = (0.0, 0.5)  # steering, throttle


def _make_one():
    from rc_testbed.suite import gym_adapter  # noqa: F401  (registers the ids)

    env = gymnasium.make(TASK, task_kwargs=TASK_KWARGS)
    env.reset(seed=0)
    _one_env_rate(env, 3)  # the first steps allocate GL buffers: not part of any rate
    return env


def _one_env_rate(env, steps: int | None = None, until: float | None = None) -> float:
    """Steps/s of one env over `steps` steps, or until the perf_counter time `until`."""
    action = np.array(ACTION, dtype=np.float32)
    start, done = time.perf_counter(), 0
    while (steps is not None and done < steps) or (until is not None and time.perf_counter() < until):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
        done += 1
    return done / (time.perf_counter() - start)


def _vector_rate(envs, steps: int) -> float:
    batch = np.tile(np.array(ACTION, dtype=np.float32), (envs.num_envs, 1))
    start = time.perf_counter()
    for _ in range(steps):
        envs.step(batch)  # ended sub-envs reset on their next step (next-step autoreset)
    return envs.num_envs * steps / (time.perf_counter() - start)


class _CostlessEnv(gymnasium.Env):
    """Returns one fixed observation and info at no cost: what an async step costs with no env in it."""

    def __init__(self, observation_space, observation, info):
        self.observation_space = observation_space
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._observation, self._info = observation, info

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._observation, self._info

    def step(self, action):
        return self._observation, 0.0, False, False, self._info


def _free_running_worker(barrier, results, rounds: int, seconds: float) -> None:
    """One of the free pair (a spawned process): each round, step alone for `seconds` after the barrier."""
    env = _make_one()
    for _ in range(rounds):
        barrier.wait()
        results.put(_one_env_rate(env, until=time.perf_counter() + seconds))
    barrier.wait()  # alive until the parent has read every process's CPU time
    env.close()


def _cpu_s(pids: list[int]) -> tuple[float, float] | None:
    """(CPU seconds every process used, CPU seconds `pids` used), both since boot; None off Linux."""
    try:
        with open("/proc/stat") as f:
            user, nice, system, _, _, irq, softirq, steal = map(int, f.readline().split()[1:9])
        own = 0
        for pid in pids:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            own += int(fields[11]) + int(fields[12])  # utime, stime
    except (OSError, ValueError):
        return None
    tick = os.sysconf("SC_CLK_TCK")
    return (user + nice + system + irq + softirq + steal) / tick, own / tick


def _spread(rates: list[float]) -> str:
    return f"median of {len(rates)}, {min(rates):.0f}-{max(rates):.0f}"


def run(quick: bool = False) -> list[Figure]:
    from gymnasium.vector import AsyncVectorEnv

    steps, rounds = (30, 1) if quick else (200, 5)
    pair_seconds = 0.15 if quick else 0.5  # about as long as one async round
    context = multiprocessing.get_context("spawn")
    barrier, results = context.Barrier(3), context.Queue()
    pair = [
        context.Process(target=_free_running_worker, args=(barrier, results, rounds, pair_seconds), daemon=True)
        for _ in range(2)
    ]
    for process in pair:
        process.start()
    single = _make_one()
    observation, info = single.reset(seed=0)
    costless = functools.partial(_CostlessEnv, single.observation_space, observation, info)
    overhead_inline = InlineAsyncVectorEnv([costless, costless], context="spawn")
    overhead_gym = AsyncVectorEnv([costless, costless], context="spawn")
    sync = gymnasium.make_vec(TASK, 2, vectorization_mode="sync", task_kwargs=TASK_KWARGS)
    start = time.perf_counter()
    spawned = gymnasium.make_vec(TASK, 2, task_kwargs=TASK_KWARGS)
    assert isinstance(spawned, InlineAsyncVectorEnv)  # the ids' vector entry point
    spawned.reset(seed=0)
    startup_s = time.perf_counter() - start
    spin_s = spawned.spin_s
    blocking = gymnasium.make_vec(TASK, 2, spin_s=0, task_kwargs=TASK_KWARGS)
    assert isinstance(blocking, InlineAsyncVectorEnv) and blocking.spin_s == 0
    gym_async = gymnasium.make_vec(TASK, 2, inline=False, task_kwargs=TASK_KWARGS)
    assert isinstance(gym_async, AsyncVectorEnv)
    names = ("one", "async", "blocking", "gym_async", "sync", "pair", "costless", "costless_gym")
    rates: dict[str, list[float]] = {k: [] for k in names}
    workers = [
        *spawned.processes,
        *blocking.processes,
        *gym_async.processes,
        *overhead_inline.processes,
        *overhead_gym.processes,
        *pair,
    ]
    pids = [os.getpid()] + [p.pid for p in workers if p.pid is not None]
    try:
        for envs in (sync, blocking, gym_async, overhead_inline, overhead_gym):
            envs.reset(seed=0)
        for envs in (sync, spawned, blocking, gym_async):
            _vector_rate(envs, 3)
        cpu_before, wall_before = _cpu_s(pids), time.perf_counter()
        for _ in range(rounds):
            rates["one"].append(_one_env_rate(single, steps))
            rates["async"].append(_vector_rate(spawned, steps))
            rates["blocking"].append(_vector_rate(blocking, steps))
            rates["gym_async"].append(_vector_rate(gym_async, steps))
            rates["sync"].append(_vector_rate(sync, steps))
            rates["costless"].append(_vector_rate(overhead_inline, 5 * steps))
            rates["costless_gym"].append(_vector_rate(overhead_gym, 5 * steps))
            barrier.wait(timeout=300)  # the pair is built and waiting: now it runs, and nothing else does
            rates["pair"].append(results.get(timeout=300) + results.get(timeout=300))
        cpu_after, wall_s = _cpu_s(pids), time.perf_counter() - wall_before
        barrier.wait(timeout=300)
    except BaseException:
        # Frees a worker of the pair waiting at the barrier. Only on failure: aborting after the
        # last wait has released everyone can still break it for a worker not yet woken.
        barrier.abort()
        raise
    finally:
        for envs in (single, sync, spawned, blocking, gym_async, overhead_inline, overhead_gym):
            envs.close()
        for process in pair:
            process.join(timeout=60)
    one, async_, blocking_, gym_, sync_, pair_ = (
        statistics.median(rates[k]) for k in ("one", "async", "blocking", "gym_async", "sync", "pair")
    )
    ratios = [a / o for a, o in zip(rates["async"], rates["one"])]
    blocking_ratios = [a / o for a, o in zip(rates["blocking"], rates["one"])]
    others = "other processes' CPU use unknown"
    if cpu_before is not None and cpu_after is not None:
        other_cores = ((cpu_after[0] - cpu_before[0]) - (cpu_after[1] - cpu_before[1])) / wall_s
        others = f"other processes (and hypervisor steal) used {max(other_cores, 0.0):.2f} cores meanwhile"
    return [
        Figure(
            "vector.one_env_pixels_steps_per_s", one, "steps/s", f"lane_keep, 160 px fisheye; {_spread(rates['one'])}"
        ),
        Figure(
            "vector.async2_pixels_steps_per_s",
            async_,
            "steps/s",
            f"make_vec's default: env 0 here, env 1 in a spawned worker, polling {1000 * spin_s:.0f} ms before "
            f"blocking; {async_ / one:.2f}x one env, {async_ / pair_:.2f} of the free pair; {_spread(rates['async'])}",
        ),
        Figure(
            "vector.async2_blocking_pixels_steps_per_s",
            blocking_,
            "steps/s",
            f"the same with blocking waits (spin_s=0), the baseline of the polling; {blocking_ / one:.2f}x one env, "
            f"per round {min(blocking_ratios):.2f}-{max(blocking_ratios):.2f}; {_spread(rates['blocking'])}",
        ),
        Figure(
            "vector.gymnasium_async2_pixels_steps_per_s",
            gym_,
            "steps/s",
            f"Gymnasium's AsyncVectorEnv (inline=False), 2 spawned workers; {gym_ / one:.2f}x one env; "
            f"{_spread(rates['gym_async'])}",
        ),
        Figure(
            "vector.sync2_pixels_steps_per_s",
            sync_,
            "steps/s",
            f"2 envs in one process; {sync_ / one:.2f}x one env (same run); {_spread(rates['sync'])}",
        ),
        Figure(
            "vector.free_pair_pixels_steps_per_s",
            pair_,
            "steps/s",
            f"2 independent processes, no messages: the machine's bound; {pair_ / one:.2f}x one env; "
            f"{_spread(rates['pair'])}",
        ),
        Figure(
            "vector.async2_speedup",
            statistics.median(ratios),
            "x",
            f"vector env of 2 / one env, per round {min(ratios):.2f}-{max(ratios):.2f} (target >= 1.7 on 2 cores); "
            f"{os.cpu_count()} cores, {others}",
        ),
        Figure(
            "vector.async2_overhead_ms_per_step",
            1000 * 2 / statistics.median(rates["costless"]),
            "ms",
            "one step of the 2-env vector env over envs that cost nothing (same observations and info): "
            f"the serial part of every step (Gymnasium's AsyncVectorEnv: "
            f"{1000 * 2 / statistics.median(rates['costless_gym']):.2f} ms)",
        ),
        Figure("vector.async2_startup_s", startup_s, "s", "make_vec and the first reset: one spawned interpreter"),
    ]

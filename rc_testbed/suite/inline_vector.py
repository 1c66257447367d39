"""A vector env whose first sub-environment steps in the calling process, the rest in workers.

Gymnasium's `AsyncVectorEnv` leaves the calling process idle while its workers step,
and then spends part of every step on its own bookkeeping (reading the workers'
replies, copying observations, batching infos) while the workers wait for the next
actions. On a machine with as many cores as environments, a core is then idle for
that part of every step. `InlineAsyncVectorEnv` sends the workers their actions, steps
sub-environment 0 itself meanwhile, and only then collects the workers' results: one
process fewer than sub-environments and no idle core (2 envs on 2 cores: one worker).

It is a Gymnasium `VectorEnv` with the semantics of the pair it is built from: a
`SyncVectorEnv` of one env and an `AsyncVectorEnv` of the others, both with the same
autoreset mode, so observations, rewards, terminations, infos (keys and masks) and
seeds (`reset(seed=s)` gives sub-environment i the seed s + i) are what an
`AsyncVectorEnv` of all of them returns. Observations are copies, as there. Infos are
batched once, by Gymnasium's own `VectorEnv._add_info` on this env, in sub-environment
order: each half hands its sub-environments' infos to it at their index in the whole
(`_JointInfos`), so no half builds a batch of its own to be merged afterwards.

Waiting without sleeping (`spin_s`). A process blocked on a pipe sleeps, and waking it
costs the waker a scheduler round trip; on a virtual machine, whose idle virtual CPUs
halt, that wake-up is slow enough to matter at every step (`rc-testbed bench --only
vector` on the project's 2-core VM, lane_keep with the fisheye, 2 envs: 1.51-1.61x one
env with blocking waits against 1.64-1.73x with polling ones, same runs). So each side
polls its pipe without blocking for up to `spin_s` seconds before it blocks as before:
a worker after sending its result (the next action usually follows within a step),
this process after stepping env 0 (the workers' results usually follow within a
step). A wait longer than `spin_s` blocks, so an idle vector env burns no CPU beyond
it. Spinning pays only when every process has a core of its own, so the default
(`spin_s=None`) spins 2 ms when num_envs is at most the cores this process may run on
and not at all otherwise. The workers run Gymnasium's own worker loop; only its pipe's
`recv` spins first.
"""

from __future__ import annotations

import contextlib
import functools
import os
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, cast

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array, iterate

try:  # Gymnasium's worker loop: private, so a release without it falls back to blocking waits.
    from gymnasium.vector.async_vector_env import _async_worker
except ImportError:  # pragma: no cover - depends on the installed Gymnasium
    _async_worker = None  # type: ignore[assignment]

DEFAULT_SPIN_S = 0.002  # longer than one step's bookkeeping between a result and the next action

# Spaces whose batch is one array with the sub-environments on its first axis.
_ARRAY_SPACES = (spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)


def split_batch(space: gymnasium.Space, batch, first: int) -> tuple[Any, Any]:
    """A batch of `space` items -> (its first `first` items, the rest), each batched again.

    Arrays are sliced (Dict and Tuple spaces key by key); any other space goes through
    Gymnasium's `iterate` and `concatenate`, which build batched spaces and cost far more.
    """
    if isinstance(space, _ARRAY_SPACES):
        batch = np.asarray(batch)
        return batch[:first], batch[first:]
    if isinstance(space, spaces.Dict):
        parts = {key: split_batch(sub, batch[key], first) for key, sub in space.spaces.items()}
        return {k: v[0] for k, v in parts.items()}, {k: v[1] for k, v in parts.items()}
    if isinstance(space, spaces.Tuple):
        pairs = [split_batch(sub, part, first) for sub, part in zip(space.spaces, batch)]
        return tuple(p[0] for p in pairs), tuple(p[1] for p in pairs)
    items = list(iterate(batch_space(space, _batch_size(batch)), batch))
    return _batch(space, items[:first]), _batch(space, items[first:])


def join_batches(space: gymnasium.Space, head, n_head: int, tail, n_tail: int):
    """Two batches of `space` items (n_head, n_tail long) -> one new batch of n_head + n_tail."""
    if isinstance(space, _ARRAY_SPACES):
        return np.concatenate([head, tail])
    if isinstance(space, spaces.Dict):
        return {key: join_batches(sub, head[key], n_head, tail[key], n_tail) for key, sub in space.spaces.items()}
    if isinstance(space, spaces.Tuple):
        return tuple(join_batches(sub, h, n_head, t, n_tail) for sub, h, t in zip(space.spaces, head, tail))
    return _batch(space, [*iterate(batch_space(space, n_head), head), *iterate(batch_space(space, n_tail), tail)])


def _batch(space: gymnasium.Space, items: list) -> Any:
    out = create_empty_array(space, len(items))
    assert out is not None  # None only for spaces Gymnasium cannot batch
    return concatenate(space, items, out)


def _batch_size(batch) -> int:
    """How many items a batch holds (the leading axis of its first array)."""
    while isinstance(batch, dict | tuple):
        batch = next(iter(batch.values())) if isinstance(batch, dict) else batch[0]
    return len(batch)


class _JointInfos:
    """A vector env half whose infos go, while `joint` is set, into the whole env's info dict.

    `joint` is (whole env, its info dict being built, index of this half's first
    sub-environment): every `_add_info` call of the half becomes the whole env's own
    call at that index, so the result is what one vector env of all sub-environments
    batches, masks, dtypes and nested dicts included (Gymnasium's code, not a copy).
    """

    joint: tuple[gymnasium.vector.VectorEnv, dict, int] | None = None

    def _add_info(self, vector_infos: dict[str, Any], env_info: dict[str, Any], env_num: int) -> dict[str, Any]:
        if self.joint is None:
            return super()._add_info(vector_infos, env_info, env_num)  # type: ignore[misc]
        whole, infos, first = self.joint
        return whole._add_info(infos, env_info, first + env_num)


class _LocalHalf(_JointInfos, SyncVectorEnv):
    """Sub-environment 0, stepped in this process."""


class _RemoteHalf(_JointInfos, AsyncVectorEnv):
    """Sub-environments 1 to num_envs - 1, in workers; `_add_info` runs here, in step_wait and reset_wait."""


def available_cores() -> int:
    """CPU cores this process may run on (its affinity where the OS says, else all of them)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def resolve_spin_s(spin_s: float | None, num_envs: int) -> float:
    """Seconds to poll before blocking: `spin_s` itself, or the default for `num_envs` processes."""
    if spin_s is None:
        return DEFAULT_SPIN_S if num_envs <= available_cores() else 0.0
    spin_s = float(spin_s)
    if not spin_s >= 0:
        raise ValueError(f"spin_s must be >= 0 seconds (0 never spins), got {spin_s!r}")
    return spin_s


def spin_until_readable(pipes: Sequence, spin_s: float) -> bool:
    """Poll `pipes` without blocking until each has data or `spin_s` has passed; True if all have."""
    deadline = time.perf_counter() + spin_s
    waiting = [pipe for pipe in pipes if pipe is not None and not pipe.closed]
    while True:
        waiting = [pipe for pipe in waiting if not pipe.poll(0)]
        if not waiting:
            return True
        if time.perf_counter() >= deadline:
            return False


class SpinningPipe:
    """A worker's end of its pipe whose `recv` polls for up to `spin_s` before it blocks."""

    def __init__(self, pipe, spin_s: float):
        self._pipe = pipe
        self._spin_s = spin_s

    def recv(self):
        spin_until_readable([self._pipe], self._spin_s)
        return self._pipe.recv()

    def __getattr__(self, name: str):
        return getattr(self._pipe, name)  # send, close, poll, ...: the pipe's own


def spinning_worker(spin_s: float, index: int, env_fn, pipe, *args) -> None:
    """Gymnasium's worker loop on a `SpinningPipe` (a spawned worker's target, with spin_s bound)."""
    assert _async_worker is not None  # only passed as a worker when Gymnasium has one
    _async_worker(index, env_fn, cast(Any, SpinningPipe(pipe, spin_s)), *args)


class InlineAsyncVectorEnv(gymnasium.vector.VectorEnv):
    """`num_envs` sub-environments: number 0 in this process, the others in `AsyncVectorEnv` workers."""

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gymnasium.Env]],
        context: str | None = "spawn",
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        shared_memory: bool = True,
        spin_s: float | None = None,
    ):
        if len(env_fns) < 2:
            raise ValueError(f"InlineAsyncVectorEnv needs 2 or more sub-environments, got {len(env_fns)}")
        mode = AutoresetMode(autoreset_mode)
        self.spin_s = resolve_spin_s(spin_s, len(env_fns))
        if _async_worker is None:
            self.spin_s = 0.0  # this Gymnasium has no worker loop to wrap: blocking waits only
        worker = functools.partial(spinning_worker, self.spin_s) if self.spin_s > 0 else None
        # copy=False: join_batches builds new arrays from both halves, so neither half copies first.
        self.local = _LocalHalf(env_fns[:1], copy=False, autoreset_mode=mode)
        self.remote = _RemoteHalf(
            env_fns[1:], context=context, autoreset_mode=mode, shared_memory=shared_memory, copy=False, worker=worker
        )
        self.num_envs = len(env_fns)
        self.single_observation_space = self.local.single_observation_space
        self.single_action_space = self.local.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = dict(self.local.metadata)
        self.metadata["autoreset_mode"] = mode
        self.render_mode = self.local.render_mode

    @property
    def context(self) -> str | None:
        """The workers' multiprocessing start method."""
        return self.remote.context

    @property
    def processes(self) -> list:
        """The worker processes (sub-environments 1 to num_envs - 1)."""
        return self.remote.processes

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        n_remote = self.num_envs - 1
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"reset(seed=[...]) needs {self.num_envs} seeds, one a sub-environment, got {len(seeds)}"
                )
        mask = self._reset_mask(options)
        if mask is None:
            local_options = remote_options = options
            reset_local = reset_remote = True
        else:
            # Each half resets only if its part of the mask has a True (Gymnasium refuses an all-False
            # mask); a half left alone returns its current observations and an empty info.
            local_options = {**(options or {}), "reset_mask": mask[:1]}
            remote_options = {**(options or {}), "reset_mask": mask[1:]}
            reset_local, reset_remote = bool(mask[0]), bool(mask[1:].any())
        if reset_remote:
            self.remote.reset_async(seed=seeds[1:], options=remote_options)
        with self._joint_infos() as infos:
            try:
                obs_local = self.local.reset(seed=seeds[:1], options=local_options)[0] if reset_local else None
            except BaseException:
                if reset_remote:
                    self._collect_after_error(self.remote.reset_wait)
                raise
            obs_remote = self.remote.reset_wait()[0] if reset_remote else self.remote.observations
        if obs_local is None:
            obs_local = self.local._observations
        return join_batches(self.single_observation_space, obs_local, 1, obs_remote, n_remote), infos

    @contextlib.contextmanager
    def _joint_infos(self) -> Iterator[dict]:
        """The info dict both halves batch into while the block runs (see `_JointInfos`)."""
        infos: dict = {}
        self.local.joint, self.remote.joint = (self, infos, 0), (self, infos, 1)
        try:
            yield infos
        finally:
            self.local.joint = self.remote.joint = None

    def _reset_mask(self, options: dict[str, Any] | None) -> np.ndarray | None:
        """`options["reset_mask"]`, checked as Gymnasium checks it, or None when not given."""
        if options is None or "reset_mask" not in options:
            return None
        mask = options["reset_mask"]
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
            raise TypeError(f"`options['reset_mask']` must be a numpy array of dtype np.bool_, got {mask!r}")
        if mask.shape != (self.num_envs,) or not mask.any():
            raise ValueError(
                f"`options['reset_mask']` must have shape ({self.num_envs},) and at least one True, got {mask}"
            )
        return mask

    @staticmethod
    def _collect_after_error(wait: Callable[[], Any]) -> None:
        """Collect the workers' pending call after this process's half failed, so the error raised is
        that one and not a later "pending call"; a worker's own error has been logged by Gymnasium."""
        try:
            wait()
        except Exception:  # noqa: S110
            pass

    def step(self, actions):
        n_remote = self.num_envs - 1
        local_actions, remote_actions = split_batch(self.single_action_space, actions, 1)
        self.remote.step_async(remote_actions)  # the workers step while this process steps env 0
        with self._joint_infos() as infos:
            try:
                obs_l, rew_l, term_l, trunc_l, _ = self.local.step(local_actions)
            except BaseException:
                self._collect_after_error(self.remote.step_wait)
                raise
            if self.spin_s > 0:
                spin_until_readable(self.remote.parent_pipes, self.spin_s)  # then step_wait finds them ready
            obs_r, rew_r, term_r, trunc_r, _ = self.remote.step_wait()
        return (
            join_batches(self.single_observation_space, obs_l, 1, obs_r, n_remote),
            np.concatenate([rew_l, rew_r]),
            np.concatenate([term_l, term_r]),
            np.concatenate([trunc_l, trunc_r]),
            infos,
        )

    def render(self):
        frames = [*(self.local.render() or ()), *(self.remote.render() or ())]
        return tuple(frames) if frames else None

    def call(self, name: str, *args, **kwargs) -> tuple[Any, ...]:
        return (*self.local.call(name, *args, **kwargs), *self.remote.call(name, *args, **kwargs))

    def get_attr(self, name: str) -> tuple[Any, ...]:
        return (*self.local.get_attr(name), *self.remote.get_attr(name))

    def set_attr(self, name: str, values: list[Any] | tuple[Any, ...] | Any) -> None:
        if isinstance(values, list | tuple):
            if len(values) != self.num_envs:
                raise ValueError(f"set_attr needs {self.num_envs} values, one a sub-environment, got {len(values)}")
            self.local.set_attr(name, list(values[:1]))
            self.remote.set_attr(name, list(values[1:]))
        else:
            self.local.set_attr(name, values)
            self.remote.set_attr(name, values)

    def close_extras(self, **kwargs: Any) -> None:
        try:
            self.remote.close(**kwargs)  # timeout, terminate: as AsyncVectorEnv.close takes them
        finally:
            self.local.close()

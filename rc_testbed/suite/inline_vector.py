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
`AsyncVectorEnv` of all of them returns. Observations are copies, as there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array, iterate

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


def merge_infos(head: dict, n_head: int, tail: dict, n_tail: int) -> dict:
    """Two vector infos (Gymnasium's `{key: values, "_key": mask}`) -> the info of the joined batch.

    A key only one side has is filled on the other as `VectorEnv._add_info` fills an
    env without it (zeros of the dtype, or None in object arrays) with its mask False.
    """
    keys = dict.fromkeys([*head, *tail])  # head's order, then keys only the tail has
    out: dict = {}
    for key in keys:
        if key.startswith("_") and key[1:] in keys:
            continue  # a mask: joined with its key
        a, b = head.get(key), tail.get(key)
        if isinstance(a, dict) or isinstance(b, dict):
            out[key] = merge_infos(a or {}, n_head, b or {}, n_tail)
        else:
            if a is None:
                assert b is not None  # the key came from one side
                a = _filled(b, n_head)
                dtype = b.dtype
            else:
                # Gymnasium types the batch by the first env that has the key (later values are cast).
                dtype = a.dtype
                if b is None:
                    b = _filled(a, n_tail)
            out[key] = np.concatenate([a, b.astype(dtype, copy=False)])
        mask_a = head.get(f"_{key}", np.zeros(n_head, dtype=np.bool_))
        mask_b = tail.get(f"_{key}", np.zeros(n_tail, dtype=np.bool_))
        out[f"_{key}"] = np.concatenate([mask_a, mask_b])
    return out


def _filled(like: np.ndarray, n: int) -> np.ndarray:
    if like.dtype == object:
        return np.full(n, None, dtype=object)
    return np.zeros((n, *like.shape[1:]), dtype=like.dtype)


def _batch_size(batch) -> int:
    """How many items a batch holds (the leading axis of its first array)."""
    while isinstance(batch, dict | tuple):
        batch = next(iter(batch.values())) if isinstance(batch, dict) else batch[0]
    return len(batch)


class InlineAsyncVectorEnv(gymnasium.vector.VectorEnv):
    """`num_envs` sub-environments: number 0 in this process, the others in `AsyncVectorEnv` workers."""

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gymnasium.Env]],
        context: str | None = "spawn",
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        shared_memory: bool = True,
    ):
        if len(env_fns) < 2:
            raise ValueError(f"InlineAsyncVectorEnv needs 2 or more sub-environments, got {len(env_fns)}")
        mode = AutoresetMode(autoreset_mode)
        # copy=False: join_batches builds new arrays from both halves, so neither half copies first.
        self.local = SyncVectorEnv(env_fns[:1], copy=False, autoreset_mode=mode)
        self.remote = AsyncVectorEnv(
            env_fns[1:], context=context, autoreset_mode=mode, shared_memory=shared_memory, copy=False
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
        try:
            if reset_local:
                obs_local, info_local = self.local.reset(seed=seeds[:1], options=local_options)
            else:
                obs_local, info_local = self.local._observations, {}
        except BaseException:
            if reset_remote:
                self._collect_after_error(self.remote.reset_wait)
            raise
        if reset_remote:
            obs_remote, info_remote = self.remote.reset_wait()
        else:
            obs_remote, info_remote = self.remote.observations, {}
        space = self.single_observation_space
        return join_batches(space, obs_local, 1, obs_remote, n_remote), merge_infos(
            info_local, 1, info_remote, n_remote
        )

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
        try:
            obs_l, rew_l, term_l, trunc_l, info_l = self.local.step(local_actions)
        except BaseException:
            self._collect_after_error(self.remote.step_wait)
            raise
        obs_r, rew_r, term_r, trunc_r, info_r = self.remote.step_wait()
        return (
            join_batches(self.single_observation_space, obs_l, 1, obs_r, n_remote),
            np.concatenate([rew_l, rew_r]),
            np.concatenate([term_l, term_r]),
            np.concatenate([trunc_l, trunc_r]),
            merge_infos(info_l, 1, info_r, n_remote),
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

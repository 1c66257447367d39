"""Gymnasium adapter: every suite task as `rc_testbed/<TaskName>-v1`, single and vectorised.

    import gymnasium, rc_testbed.suite.gym_adapter  # registers the ids
    env = gymnasium.make("rc_testbed/OvertakeStraight-v1", task_kwargs={"pixels": True})

(or `gymnasium.make("rc_testbed.suite.gym_adapter:rc_testbed/OvertakeStraight-v1")`,
which imports this module itself: the form to give code that runs in a fresh
process). Single-agent tasks only; for the two-agent mode use
`rc_testbed.suite.load` directly.

`terminated` is True at the task's terminal statuses (crash, off track, success),
`truncated` at the time limit. `info` carries `status`, `reward_terms` and
`applied_command` (after clipping).

Observations for learners: `flat_state=True` wraps the env in
`rc_testbed.suite.wrappers.FlatState` (one flat float32 vector of every non-image
term, the fisheye kept as an image in a Dict when pixels are on); a list of term
names keeps only those. SB3's `check_env` passes on it, pixels on and off.

Vector environments

    envs = gymnasium.make_vec("rc_testbed/LaneKeep-v1", num_envs=2)   # env 0 here, the rest in spawned workers
    envs = gymnasium.make_vec("rc_testbed/LaneKeep-v1", num_envs=2, inline=False)  # Gymnasium's AsyncVectorEnv
    envs = gymnasium.make_vec("rc_testbed/LaneKeep-v1", num_envs=2, vectorization_mode="async",
                              vector_kwargs={"context": "spawn"})     # the same through Gymnasium's own path
    envs = gymnasium.make_vec("rc_testbed/LaneKeep-v1", num_envs=2, vectorization_mode="sync")

Environment keywords (`task_kwargs={"pixels": True}`, `flat_state=True`) go to
every sub-environment in each form. Without `vectorization_mode` the ids' vector
entry point (`make_vector_env`) builds an `InlineAsyncVectorEnv`: sub-environment 0
steps in this process while the others step in an `AsyncVectorEnv`'s workers, so
2 envs need one worker and no core waits out Gymnasium's bookkeeping (same results,
tests/test_suite_vector.py; `inline=False` for a plain `AsyncVectorEnv`). Workers are
*spawned*: each starts its own interpreter, EGL display and GL context, which a
forked worker would instead copy from its parent (dm_control opens the EGL display
when it is imported; Mesa's llvmpipe survives that, GPU drivers need not). There
`context`, `autoreset_mode`, `shared_memory` and `inline` are plain keywords (Gymnasium
takes no `wrappers` or `vector_kwargs` on that path: use the explicit modes for
those). With `vectorization_mode="async"` Gymnasium uses Python's default start
method (fork on Linux before Python 3.14) unless `vector_kwargs={"context":
"spawn"}` says otherwise, and a pixel env created in a forked process warns.
Spawned workers re-import the main module: scripts need the
`if __name__ == "__main__":` guard.

Autoreset (Gymnasium's default, `AutoresetMode.NEXT_STEP`; tests/test_suite_vector.py
checks it on the installed version): the step on which sub-environment i ends
returns its last observation with `terminated` or `truncated` set; the *next*
`step` ignores i's action, resets i and returns the reset observation with reward
0.0 and `terminated = truncated = False`. Pass `autoreset_mode="SameStep"` to get
the reset observation in the ending step and the last one in `info["final_obs"]`
(SB3's VecEnvs reset in the same step too and put it in
`info["terminal_observation"]`).

Seeds: `env.reset(seed=s)` reseeds the task's random state with s, so the episode is
the one `suite.load(..., task_kwargs={"random": s})` starts with; later resets
without a seed continue that sequence. `envs.reset(seed=s)` gives sub-environment i
the seed s + i, and autoresets continue each sub-environment's own sequence: the
same seed and actions give the same observations, sync or async.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING

import gymnasium
import mujoco
import numpy as np
from dm_env import specs
from gymnasium import spaces
from gymnasium.vector import AsyncVectorEnv, AutoresetMode

from rc_testbed import suite
from rc_testbed.suite.inline_vector import InlineAsyncVectorEnv
from rc_testbed.suite.wrappers import FlatState

if TYPE_CHECKING:
    import mujoco

ENV_VERSION = 1  # v1: every car drives through the vehicle interface (the paper car by default)

# A process that did not import this module itself but has it was forked from one that
# did, and holds a copy of that process's EGL state (see the module docstring).
_IMPORTED_IN_PID = os.getpid()


def env_id(domain: str, task: str) -> str:
    camel = "".join(part.capitalize() for part in task.split("_"))
    return f"rc_testbed/{camel}-v{ENV_VERSION}"


def _space(spec: specs.Array) -> spaces.Space:
    if isinstance(spec, specs.BoundedArray):
        low = np.broadcast_to(spec.minimum, spec.shape).astype(spec.dtype)
        high = np.broadcast_to(spec.maximum, spec.shape).astype(spec.dtype)
        return spaces.Box(low=low, high=high, shape=spec.shape, dtype=spec.dtype)
    return spaces.Box(low=-np.inf, high=np.inf, shape=spec.shape, dtype=spec.dtype)


class RCGymEnv(gymnasium.Env):
    """One suite task behind the Gymnasium API."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, domain: str, task: str, task_kwargs=None, environment_kwargs=None, render_mode=None):
        task_kwargs = dict(task_kwargs or {})
        if task_kwargs.get("agents", 1) != 1:
            raise ValueError("the Gymnasium adapter is single-agent; use rc_testbed.suite.load for agents > 1")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self._env = suite.load(domain, task, task_kwargs, environment_kwargs)
        if self._env.task.common.pixels and os.getpid() != _IMPORTED_IN_PID:
            warnings.warn(
                "a pixel env in a forked process renders with a copy of its parent's EGL state; start "
                "workers with spawn: gymnasium.make_vec(id, num_envs) or vector_kwargs={'context': 'spawn'}",
                RuntimeWarning,
                stacklevel=2,
            )
        self.observation_space: spaces.Dict = spaces.Dict(
            {name: _space(spec) for name, spec in self._env.observation_spec().items()}
        )
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(2,), dtype=np.float32)
        self._renderer: mujoco.Renderer | None = None

    @property
    def dm_env(self):
        """The underlying dm_control environment."""
        return self._env

    def _obs(self, observation) -> dict:
        return {
            name: np.asarray(value, dtype=self.observation_space[name].dtype).copy()
            for name, value in observation.items()
        }

    def _info(self) -> dict:
        task = self._env.task
        return {
            "status": task.status,
            "reward_terms": dict(task.reward_terms[0]),
            "applied_command": task.applied_commands[0].copy(),
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            # dm_control's Task keeps its RandomState in `_random` (read through `task.random`),
            # and draws every episode's randomness from it: replacing it reseeds the task.
            self._env.task._random = np.random.RandomState(seed)
        timestep = self._env.reset()
        return self._obs(timestep.observation), self._info()

    def step(self, action):
        timestep = self._env.step(np.asarray(action, dtype=np.float64))
        status = self._env.task.status
        terminated = bool(timestep.last() and timestep.discount == 0.0)
        truncated = bool(timestep.last() and not terminated)
        info = self._info()
        return (
            self._obs(timestep.observation),
            float(timestep.reward or 0.0),
            terminated,
            truncated,
            {**info, "status": status},
        )

    def render(self):
        if self.render_mode != "rgb_array":
            return None

        physics = self._env.physics
        if self._renderer is None:
            self._renderer = mujoco.Renderer(physics.model.ptr, 240, 320)
        self._renderer.update_scene(physics.data.ptr, physics.fleet.handles[0].chase_camera)
        return self._renderer.render().copy()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._env.close()


def make_env(
    domain: str,
    task: str,
    task_kwargs=None,
    environment_kwargs=None,
    render_mode=None,
    flat_state: bool | Sequence[str] = False,
) -> gymnasium.Env:
    """The ids' entry point: an `RCGymEnv`, in `FlatState` when `flat_state` is True or a list of terms."""
    if isinstance(flat_state, str):
        raise TypeError(f"flat_state takes True or a list of term names, got the string {flat_state!r}")
    env = RCGymEnv(domain, task, task_kwargs, environment_kwargs, render_mode)
    if flat_state is False:
        return env
    return FlatState(env, None if flat_state is True else flat_state)


# gymnasium.make reads an entry point's render modes from its `metadata`, class or function.
make_env.metadata = RCGymEnv.metadata  # type: ignore[attr-defined]


def make_vector_env(
    num_envs: int,
    domain: str,
    task: str,
    context: str | None = "spawn",
    autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
    shared_memory: bool = True,
    inline: bool = True,
    spin_s: float | None = None,
    **env_kwargs,
) -> AsyncVectorEnv | InlineAsyncVectorEnv:
    """The ids' vector entry point (`gymnasium.make_vec(id, num_envs)`).

    With `inline` (the default, num_envs >= 2) sub-environment 0 steps in this process while
    num_envs - 1 spawned workers step the others (`InlineAsyncVectorEnv`: no core idles
    while the workers step); `inline=False` gives Gymnasium's `AsyncVectorEnv` with
    num_envs workers. Both return the same results. `env_kwargs` (task_kwargs,
    flat_state, ...) go to every sub-environment; `context` is the workers' start
    method (spawn: see the module docstring). `spin_s` is how long the inline env's
    processes poll before they block (None: 2 ms when every process has a core; 0: never;
    see rc_testbed/suite/inline_vector.py); Gymnasium's `AsyncVectorEnv` always blocks.
    """
    # The "module:id" form imports this module, and so registers the ids, in each fresh worker.
    make_one = functools.partial(gymnasium.make, f"{__name__}:{env_id(domain, task)}", **env_kwargs)
    if spin_s and not (inline and num_envs >= 2):
        raise ValueError("spin_s applies to the inline vector env (inline=True, num_envs >= 2): drop spin_s")
    if inline and num_envs >= 2:
        return InlineAsyncVectorEnv(
            [make_one] * num_envs,
            context=context,
            autoreset_mode=autoreset_mode,
            shared_memory=shared_memory,
            spin_s=spin_s,
        )
    return AsyncVectorEnv(
        [make_one] * num_envs, context=context, autoreset_mode=autoreset_mode, shared_memory=shared_memory
    )


def register_all() -> list[str]:
    """Register every suite task with Gymnasium; returns the ids."""
    ids = []
    for domain, task in suite.ALL_TASKS:
        name = env_id(domain, task)
        if name not in gymnasium.registry:
            gymnasium.register(
                id=name,
                entry_point=f"{__name__}:make_env",
                vector_entry_point=f"{__name__}:make_vector_env",
                kwargs={"domain": domain, "task": task},
            )
        ids.append(name)
    return ids


ENV_IDS = register_all()

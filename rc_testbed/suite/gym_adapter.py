"""Gymnasium adapter: every suite task as `rc_testbed/<TaskName>-v1`.

    import gymnasium, rc_testbed.suite.gym_adapter  # registers the ids
    env = gymnasium.make("rc_testbed/OvertakeStraight-v1", task_kwargs={"pixels": True})

(or `gymnasium.make("rc_testbed.suite.gym_adapter:rc_testbed/OvertakeStraight-v1")`,
which imports this module itself). Single-agent tasks only; for the two-agent
mode use `rc_testbed.suite.load` directly.

`terminated` is True at the task's terminal statuses (crash, off track, success),
`truncated` at the time limit. `info` carries `status`, `reward_terms` and
`applied_command` (after clipping).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gymnasium
import mujoco
import numpy as np
from dm_env import specs
from gymnasium import spaces

from rc_testbed import suite

if TYPE_CHECKING:
    import mujoco

ENV_VERSION = 1  # v1: every car drives through the vehicle interface (the paper car by default)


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


def register_all() -> list[str]:
    """Register every suite task with Gymnasium; returns the ids."""
    ids = []
    for domain, task in suite.ALL_TASKS:
        name = env_id(domain, task)
        if name not in gymnasium.registry:
            gymnasium.register(
                id=name,
                entry_point="rc_testbed.suite.gym_adapter:RCGymEnv",
                kwargs={"domain": domain, "task": task},
            )
        ids.append(name)
    return ids


ENV_IDS = register_all()

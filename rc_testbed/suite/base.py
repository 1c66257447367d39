"""What every RC-car task shares: commands, progress, statuses, observations, pixels.

A task owns episode start, observation, reward and termination (dm_control's
contract). Subclasses say where the cars start (`place_cars`), who drives the
scripted cars (`scripted_drivers`) and when the scenario is won (`check_outcome`).

Episode statuses (`task.status`, and `info["status"]` in the Gymnasium adapter):
  running            the episode goes on
  lap_complete       the ego finished the laps the task asked for (success)
  overtake_complete  the ego passed the other car and is back in its lane (success)
  crashed            the ego touched another car or an obstacle
  off_track          the ego's centre left the track surface
  immobilized        the ego has not moved for `immobilized_after_s` (arena only)
  time_up            the time limit was reached
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import mujoco
import numpy as np
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from rc_testbed.suite import rewards
from rc_testbed.suite.physics import RCPhysics
from rc_testbed.suite.randomization import RandomizationConfig, randomize
from rc_testbed.world.fleet import CAR_HALF_WIDTH_M, CarState
from rc_testbed.world.track import LANES, in_lane, on_track, progress_delta

CONTROL_TIMESTEP_S = 0.04  # the paper's 25 Hz
TERMINAL_STATUSES = ("lap_complete", "overtake_complete", "crashed", "off_track", "immobilized")
SUCCESS_STATUSES = ("lap_complete", "overtake_complete")
ALL_STATUSES = ("running", "time_up") + TERMINAL_STATUSES


@dataclass(frozen=True)
class CommonConfig:
    """Options every task takes as keywords."""

    agents: int = 1  # 1: the ego acts, others are scripted; N: cars 0..N-1 all take actions
    pixels: bool = False  # add the 160x160 fisheye image to the observations
    image_size: int = 160
    fov_deg: float = 185.0
    render_quality: str = "fast"  # "fast" for software GL, "quality" for GPUs
    randomization: RandomizationConfig | None = None  # None: no domain randomisation
    reward: rewards.RewardConfig = field(default_factory=rewards.RewardConfig)
    time_limit_s: float = 30.0
    actuation_latency_s: float = 0.0  # agents' commands take effect this long after the observation


class RCTask(base.Task):
    """Base class of the track and arena tasks (not registered itself)."""

    def __init__(self, common: CommonConfig, n_cars: int, random=None):
        super().__init__(random=random)
        if not 1 <= common.agents <= n_cars:
            raise ValueError(f"agents must be between 1 and the number of cars ({n_cars}), got {common.agents}")
        self.common = common
        self.n_cars = n_cars
        self.status = "running"
        self.reward_terms: list[dict[str, float]] = []
        self.progress_m = np.zeros(n_cars)
        self.top_speed_mps = np.zeros(n_cars)
        self.applied_commands = np.zeros((n_cars, 2))
        self._last_s = np.zeros(n_cars)
        self._drivers: dict[int, object] = {}
        self._renderer = None
        self._nominal = None

    # ----- hooks for subclasses -------------------------------------------------
    def place_cars(self, physics: RCPhysics) -> None:
        raise NotImplementedError

    def scripted_drivers(self, physics: RCPhysics) -> dict[int, object]:
        """Drivers of the cars that take no actions, by car index."""
        return {}

    def check_outcome(self, physics: RCPhysics, states: list[CarState]) -> str | None:
        """A success status, or None while the scenario goes on."""
        return None

    def extra_observations(self, physics: RCPhysics, agent: int) -> dict[str, np.ndarray]:
        return {}

    def extra_observation_specs(self, physics: RCPhysics) -> dict[str, specs.Array]:
        return {}

    def check_failure(self, physics: RCPhysics, states: list[CarState]) -> str | None:
        """Failure status of the acting cars (crash, off track), or None."""
        contacts = physics.contacts()
        for agent in range(self.common.agents):
            if any(agent in pair for pair in contacts):
                return "crashed"
            # Off track once the car's centre is past the edge: half of it is on the carpet.
            if not on_track(physics.track, states[agent].lateral_m):
                return "off_track"
        return None

    # ----- dm_control Task interface ---------------------------------------------
    def initialize_episode(self, physics: RCPhysics) -> None:
        if self._nominal is None:
            self._nominal = _nominal_parameters(physics)
        if self.common.randomization is not None:
            randomize(physics, self._nominal, self.random, self.common.randomization)
        self.place_cars(physics)
        mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
        states = physics.car_states()
        self._last_s = np.array([s.s_m for s in states])
        self.progress_m[:] = 0.0
        self.top_speed_mps[:] = 0.0
        self.applied_commands[:] = 0.0
        physics.pending_commands.clear()
        self.status = "running"
        self.reward_terms = [_zero_terms() for _ in range(self.common.agents)]
        self._drivers = self.scripted_drivers(physics)
        for driver in self._drivers.values():
            # Drivers take a numpy Generator; derive it from dm_control's RandomState.
            driver.reset(np.random.default_rng(self.random.randint(2**31 - 1)))

    def action_spec(self, physics: RCPhysics):
        spec = specs.BoundedArray(
            shape=(2,), dtype=np.float64, minimum=[-1.0, -1.0], maximum=[1.0, 1.0], name="steering_throttle"
        )
        return spec if self.common.agents == 1 else [spec] * self.common.agents

    def before_step(self, action, physics: RCPhysics) -> None:
        actions = [action] if self.common.agents == 1 else list(action)
        if len(actions) != self.common.agents:
            raise ValueError(f"expected {self.common.agents} actions (one per agent), got {len(actions)}")
        for agent, act in enumerate(actions):
            act = np.asarray(act, dtype=float)
            if act.shape != (2,):
                raise ValueError(
                    f"car{agent}: action must have shape (2,) = [steering, throttle], got shape {act.shape}"
                )
            if self.common.actuation_latency_s > 0:
                due = physics.data.time + self.common.actuation_latency_s
                self.applied_commands[agent] = physics.schedule_command(agent, act[0], act[1], due)
            else:
                self.applied_commands[agent] = physics.apply_command(agent, act[0], act[1])
        states = physics.car_states() if self._drivers else None
        for index, driver in self._drivers.items():
            others = [s for s in states if s.index != index]
            out = driver.act(states[index], others, physics.data.time)
            self.applied_commands[index] = physics.apply_command(index, out.steering, out.throttle)

    def after_step(self, physics: RCPhysics) -> None:
        states = physics.car_states()
        s_now = np.array([s.s_m for s in states])
        delta = progress_delta(physics.track, self._last_s, s_now)
        self._last_s = s_now
        self.progress_m += delta
        self.top_speed_mps = np.maximum(self.top_speed_mps, [s.speed_mps for s in states])
        contacts = physics.contacts()
        status = self.check_failure(physics, states) or self.check_outcome(physics, states)
        if status is None and physics.data.time >= self.common.time_limit_s - 0.5 * CONTROL_TIMESTEP_S:
            status = "time_up"
        self.status = status or "running"
        self.reward_terms = []
        for agent in range(self.common.agents):
            lat = states[agent].lateral_m
            in_a_lane = any(in_lane(physics.track, lat, lane, CAR_HALF_WIDTH_M) for lane in LANES)
            self.reward_terms.append(
                rewards.reward_terms(
                    delta[agent],
                    in_a_lane,
                    any(agent in pair for pair in contacts),
                    self.status == "off_track",
                    self.common.reward,
                )
            )

    def get_reward(self, physics: RCPhysics):
        totals = [float(sum(terms.values())) for terms in self.reward_terms]
        return totals[0] if self.common.agents == 1 else totals

    def get_termination(self, physics: RCPhysics):
        # Discount 0 at every terminal status: nothing follows a crash or a finished scenario.
        return 0.0 if self.status in TERMINAL_STATUSES else None

    # ----- observations ----------------------------------------------------------
    def get_observation(self, physics: RCPhysics):
        states = physics.car_states()
        images = self._render(physics) if self.common.pixels else None
        observations = []
        for agent in range(self.common.agents):
            ego = states[agent]
            obs = collections.OrderedDict()
            obs["speed"] = np.array([ego.speed_mps])
            obs["pose"] = np.array([ego.x_m, ego.y_m, ego.yaw_rad])
            obs["progress"] = np.array([self.progress_m[agent]])
            obs["lateral_offset"] = np.array([ego.lateral_m])
            obs["heading_error"] = np.array([ego.heading_error_rad])
            if self.n_cars > 1:
                obs["others"] = _relative_others(physics, ego, [s for s in states if s.index != agent])
            obs.update(self.extra_observations(physics, agent))
            if images is not None:
                obs["fisheye"] = images[agent].copy()
            observations.append(obs)
        return observations[0] if self.common.agents == 1 else observations

    def observation_spec(self, physics: RCPhysics):
        spec = collections.OrderedDict()
        for name, shape in (("speed", 1), ("pose", 3), ("progress", 1), ("lateral_offset", 1), ("heading_error", 1)):
            spec[name] = specs.Array((shape,), np.float64, name=name)
        if self.n_cars > 1:
            spec["others"] = specs.Array((self.n_cars - 1, 4), np.float64, name="others")
        spec.update(self.extra_observation_specs(physics))
        if self.common.pixels:
            size = self.common.image_size
            spec["fisheye"] = specs.BoundedArray((size, size, 3), np.uint8, 0, 255, name="fisheye")
        return spec if self.common.agents == 1 else [spec] * self.common.agents

    def _render(self, physics: RCPhysics) -> np.ndarray:
        if self._renderer is None:
            from rc_testbed.fisheye import FisheyeLens, FisheyeRenderer
            from rc_testbed.gl import apply_render_quality

            apply_render_quality(physics.model.ptr, self.common.render_quality)

            mounts = [physics.fleet.handles[a].fisheye_camera for a in range(self.common.agents)]
            lens = FisheyeLens(size=self.common.image_size, fov_deg=self.common.fov_deg)
            self._renderer = FisheyeRenderer(
                physics.model.ptr, mounts, lens=lens, quality=self.common.render_quality
            )
        return self._renderer.render(physics.data.ptr)

    @property
    def lens_intrinsics(self) -> dict | None:
        return self._renderer.intrinsics() if self._renderer is not None else None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _relative_others(physics: RCPhysics, ego: CarState, others: list[CarState]) -> np.ndarray:
    """Per other car: arc-length gap ahead of the ego (m, signed), its lateral offset, speed, relative yaw."""
    rows = []
    for other in others:
        gap = float(progress_delta(physics.track, ego.s_m, other.s_m))
        yaw = float(np.angle(np.exp(1j * (other.yaw_rad - ego.yaw_rad))))
        rows.append([gap, other.lateral_m, other.speed_mps, yaw])
    return np.array(rows, dtype=np.float64).reshape(len(others), 4)


def _zero_terms() -> dict[str, float]:
    return {"progress": 0.0, "off_lane": 0.0, "contact": 0.0, "off_track": 0.0}


def _nominal_parameters(physics: RCPhysics) -> dict:
    """Copies of the model parameters that domain randomisation perturbs."""
    m = physics.model.ptr
    return {
        "geom_friction": m.geom_friction.copy(),
        "body_mass": m.body_mass.copy(),
        "body_inertia": m.body_inertia.copy(),
        "cam_pos": m.cam_pos.copy(),
        "cam_quat": m.cam_quat.copy(),
        "light_diffuse": m.light_diffuse.copy(),
        "mat_rgba": m.mat_rgba.copy(),
        "drive": list(physics.fleet.drive),
    }


class RCEnvironment(control.Environment):
    """dm_control's Environment, plus `close()` that frees the task's GL context."""

    def close(self) -> None:
        self.task.close()
        super().close()

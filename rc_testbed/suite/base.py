"""What every RC-car task shares: commands, progress, statuses, observations, pixels.

A task owns episode start, observation, reward and termination (dm_control's
contract). The base owns what every domain shares: commands (through each car's
vehicle interface, world/interface.py, for the acting and the scripted cars
alike), stepping, progress, statuses, the time limit and pixels. A domain
overrides hooks only: where the cars start (`place_cars`), who drives the scripted
cars (`scripted_drivers`), how car states are read (`car_states`: the track domain
projects onto the circuit, the arena reads world-frame poses), what moves besides
the cars (`before_physics`), bookkeeping after a step (`after_physics`), progress
(`progress_delta`), failure and success (`check_failure`, `check_outcome`), the
domain's observation terms (`domain_observations`) and its reward terms
(`domain_reward_terms`).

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
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import mujoco
import numpy as np
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from rc_testbed.fisheye import FisheyeLens, FisheyeRenderer
from rc_testbed.gl import apply_render_quality
from rc_testbed.suite import rewards
from rc_testbed.suite.physics import RCPhysics
from rc_testbed.suite.randomization import RandomizationConfig, randomize
from rc_testbed.world.fleet import CAR_HALF_WIDTH_M, CarState
from rc_testbed.world.interface import DEFAULT_PROFILE, InterfaceProfile, get_profile
from rc_testbed.world.track import LANES, in_lane, on_track, progress_delta_m
from rc_testbed.world.track_point import wrap

if TYPE_CHECKING:
    from rc_testbed.drivers.base import Driver
    from rc_testbed.fisheye import FisheyeRenderer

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
    # The camera-to-wheel chain of every car (world/interface.py): a profile name, a dict
    # ({"base": "paper", "compute_s": 0.02}) or an InterfaceProfile; "ideal" has no delay.
    interface: InterfaceProfile | str | dict = DEFAULT_PROFILE
    latency_s: float | None = None  # None: the profile's own mean delay; else its mean total delay (s)

    def __post_init__(self):
        # One resolved profile, so every artefact records the chain it ran with.
        object.__setattr__(self, "interface", get_profile(self.interface, self.latency_s))
        object.__setattr__(self, "latency_s", None)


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
        self._last_s: list[float] = [0.0] * n_cars
        self._drivers: dict[int, Driver] = {}
        self._renderer: FisheyeRenderer | None = None
        self._nominal: dict[str, Any] | None = None
        self.randomization_draws: dict = {}
        self.interface_profile = cast(InterfaceProfile, common.interface)  # CommonConfig resolved it

    # ----- hooks for subclasses -------------------------------------------------
    def place_cars(self, physics: RCPhysics) -> None:
        raise NotImplementedError

    def scripted_drivers(self, physics: RCPhysics) -> dict[int, Driver]:
        """Drivers of the cars that take no actions, by car index."""
        return {}

    def check_outcome(self, physics: RCPhysics, states: list[CarState]) -> str | None:
        """A success status, or None while the scenario goes on."""
        return None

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

    def car_states(self, physics: RCPhysics) -> list[CarState]:
        """Every car's state; the track domain projects each car onto the circuit."""
        return physics.car_states()

    def driver_states(self, physics: RCPhysics, states: list[CarState]) -> list[CarState]:
        """What a scripted driver (or the expert labelling a frame) acts on: every car one mean
        camera-to-wheel delay ahead, so its command fits the moment it takes effect."""
        return physics.predicted_states(states, physics.compensation_horizon_s)

    def before_physics(self, physics: RCPhysics) -> None:
        """Move what is not a car (kinematic obstacles) before the physics of a control step."""

    def after_physics(self, physics: RCPhysics, states: list[CarState], contacts) -> None:
        """Domain bookkeeping after the physics of a control step, before the status is decided."""

    def progress_delta(self, physics: RCPhysics, states: list[CarState]) -> Sequence[float]:
        """Signed distance (m) each car gained this step; along the track, safe at the lap wrap."""
        track, last = physics.track, self._last_s
        s_now = [s.s_m for s in states]
        self._last_s = s_now
        return [progress_delta_m(track, prev, now) for prev, now in zip(last, s_now)]

    def zero_reward_terms(self) -> dict[str, float]:
        return _zero_terms()

    def domain_reward_terms(
        self, physics: RCPhysics, states: list[CarState], agent: int, delta_m: float, contacts
    ) -> dict[str, float]:
        """The reward terms of one acting car for this step (their sum is the reward)."""
        lat = states[agent].lateral_m
        in_a_lane = any(in_lane(physics.track, lat, lane, CAR_HALF_WIDTH_M) for lane in LANES)
        return rewards.reward_terms(
            delta_m, in_a_lane, any(agent in pair for pair in contacts), self.status == "off_track", self.common.reward
        )

    def domain_observations(self, physics: RCPhysics, agent: int, states: list[CarState]) -> dict[str, np.ndarray]:
        """Observation terms after speed, pose and progress: the track frame here."""
        ego = states[agent]
        obs = collections.OrderedDict()
        obs["lateral_offset"] = np.array([ego.lateral_m])
        obs["heading_error"] = np.array([ego.heading_error_rad])
        if self.n_cars > 1:
            obs["others"] = _relative_others(physics, ego, [s for s in states if s.index != agent])
        return obs

    def domain_observation_specs(self, physics: RCPhysics) -> dict[str, specs.Array]:
        spec = collections.OrderedDict()
        for name in ("lateral_offset", "heading_error"):
            spec[name] = specs.Array((1,), np.float64, name=name)
        if self.n_cars > 1:
            spec["others"] = specs.Array((self.n_cars - 1, 4), np.float64, name="others")
        return spec

    # ----- dm_control Task interface ---------------------------------------------
    def initialize_episode(self, physics: RCPhysics) -> None:
        if self._nominal is None:
            self._nominal = _nominal_parameters(physics)
        draws = {}
        if self.common.randomization is not None:
            draws = randomize(physics, self._nominal, self.random, self.common.randomization)
        self.randomization_draws = draws  # this episode's perturbations, for the dataset's attributes
        self.place_cars(physics)
        mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
        states = self.car_states(physics)
        self._last_s = [s.s_m for s in states]
        self.progress_m[:] = 0.0
        self.top_speed_mps[:] = 0.0
        self.applied_commands[:] = 0.0
        self.status = "running"
        self.reward_terms = [self.zero_reward_terms() for _ in range(self.common.agents)]
        self._drivers = self.scripted_drivers(physics)
        for driver in self._drivers.values():
            # Drivers take a numpy Generator; derive it from dm_control's RandomState.
            driver.reset(np.random.default_rng(self.random.randint(2**31 - 1)))
        nominal_chain = cast(InterfaceProfile, self.common.interface)  # CommonConfig resolved it
        profile = nominal_chain.scaled(draws.get("delay_scale", 1.0), draws.get("servo_slew_scale", 1.0))
        self.interface_profile = profile
        # Drawn last, and only when the chain is random, so the ideal chain leaves the
        # episode's other draws as they were before interfaces existed.
        random_chain = profile.camera_fps > 0 or profile.compute_jitter_s > 0 or profile.pwm_hz > 0
        rng = np.random.default_rng(self.random.randint(2**31 - 1) if random_chain else 0)
        physics.start_interfaces(profile, rng)
        # The nominal delay, not this episode's randomised one: no cue tells a driver the draw. (The
        # rollout over that horizon uses this episode's servo speed: the expert is privileged.)
        physics.compensation_horizon_s = nominal_chain.mean_delay_s()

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
            self.applied_commands[agent] = physics.send_command(agent, act[0], act[1])
        if self._drivers:
            states = self.car_states(physics)
            if not any(getattr(driver, "sees_others", True) for driver in self._drivers.values()):
                # Drivers blind to the other cars: only their own cars are predicted (a rollout each).
                states = [states[index] for index in self._drivers]
            seen = {s.index: s for s in self.driver_states(physics, states)}
            for index, driver in self._drivers.items():
                others = [s for s in seen.values() if s.index != index]
                out = driver.act(seen[index], others, physics.data.time)
                self.applied_commands[index] = physics.send_command(index, out.steering, out.throttle)
        self.before_physics(physics)

    def after_step(self, physics: RCPhysics) -> None:
        states = self.car_states(physics)
        delta = self.progress_delta(physics, states)
        progress, top = self.progress_m, self.top_speed_mps
        # Car by car in floats: a numpy array of one or two cars costs more than the sums.
        for car, (state, gained) in enumerate(zip(states, delta)):
            progress[car] += gained
            if state.speed_mps > top[car]:
                top[car] = state.speed_mps
        contacts = physics.contacts()
        self.after_physics(physics, states, contacts)
        status = self.check_failure(physics, states) or self.check_outcome(physics, states)
        if status is None and physics.data.time >= self.common.time_limit_s - 0.5 * CONTROL_TIMESTEP_S:
            status = "time_up"
        self.status = status or "running"
        self.reward_terms = [
            self.domain_reward_terms(physics, states, agent, float(delta[agent]), contacts)
            for agent in range(self.common.agents)
        ]

    def get_reward(self, physics: RCPhysics):
        totals = [float(sum(terms.values())) for terms in self.reward_terms]
        return totals[0] if self.common.agents == 1 else totals

    def get_termination(self, physics: RCPhysics):
        # Discount 0 at every terminal status: nothing follows a crash or a finished scenario.
        return 0.0 if self.status in TERMINAL_STATUSES else None

    # ----- observations ----------------------------------------------------------
    def get_observation(self, physics: RCPhysics):
        states = self.car_states(physics)
        images = self._render(physics) if self.common.pixels else None
        observations = []
        for agent in range(self.common.agents):
            ego = states[agent]
            obs = collections.OrderedDict(
                speed=np.array([ego.speed_mps]),
                pose=np.array([ego.x_m, ego.y_m, ego.yaw_rad]),
                progress=np.array([self.progress_m[agent]]),
            )
            obs.update(self.domain_observations(physics, agent, states))
            if images is not None:
                obs["fisheye"] = images[agent].copy()
            observations.append(obs)
        return observations[0] if self.common.agents == 1 else observations

    def observation_spec(self, physics: RCPhysics):
        spec = collections.OrderedDict()
        for name, shape in (("speed", 1), ("pose", 3), ("progress", 1)):
            spec[name] = specs.Array((shape,), np.float64, name=name)
        spec.update(self.domain_observation_specs(physics))
        if self.common.pixels:
            size = self.common.image_size
            spec["fisheye"] = specs.BoundedArray((size, size, 3), np.uint8, 0, 255, name="fisheye")
        return spec if self.common.agents == 1 else [spec] * self.common.agents

    def _render(self, physics: RCPhysics) -> np.ndarray:
        if self._renderer is None:
            apply_render_quality(physics.model.ptr, self.common.render_quality)

            mounts = [physics.fleet.handles[a].fisheye_camera for a in range(self.common.agents)]
            lens = FisheyeLens(size=self.common.image_size, fov_deg=self.common.fov_deg)
            self._renderer = FisheyeRenderer(physics.model.ptr, mounts, lens=lens, quality=self.common.render_quality)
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
        gap = progress_delta_m(physics.track, ego.s_m, other.s_m)
        yaw = wrap(other.yaw_rad - ego.yaw_rad)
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

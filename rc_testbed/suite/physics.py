"""dm_control Physics for the RC-car scenes: its methods are the observation vocabulary."""

from __future__ import annotations

import logging
import math

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl.control import PhysicsError

from rc_testbed.world.commands import DriveTrainConfig
from rc_testbed.world.contact_watch import ContactWatch
from rc_testbed.world.fleet import CarState, Fleet
from rc_testbed.world.interface import CarInterface, InterfaceProfile
from rc_testbed.world.prediction import rollout_pose, with_pose
from rc_testbed.world.track import Track


class RCPhysics(dm_mujoco.Physics):
    """Physics of a scene of RC cars on a track (or in an arena, which has a track too)."""

    track: Track
    fleet: Fleet
    _touched: set[tuple[int, int]]
    _cache_key: tuple[float, bytes, bytes] | None  # the physical state `_cache` was computed for
    _cache: dict[str, list]  # "states", "contacts": what was read at that state
    _first_half_reused: bool  # `_reuses_first_half()`, read at each reset

    @classmethod
    def from_scene(cls, model: mujoco.MjModel, track: Track) -> RCPhysics:
        physics = cls.from_model(wrapper.MjModel(model))
        physics.track = track
        physics.fleet = Fleet(physics.model.ptr, track)
        physics.interfaces = []
        physics.compensation_horizon_s = 0.0  # how far ahead scripted drivers look (the task sets it)
        fleet = physics.fleet
        physics.contact_watch = ContactWatch(
            model, [h.body_id for h in fleet.handles], [h.geom_ids for h in fleet.handles], fleet.floor_geom
        )
        physics._touched = set()
        physics._cache_key, physics._cache = None, {}
        physics._first_half_reused = physics._reuses_first_half()
        return physics

    def start_interfaces(self, profile: InterfaceProfile, rng: np.random.Generator) -> None:
        """Give every car a fresh vehicle interface for an episode (same profile: identical cars)."""
        dt = float(self.model.opt.timestep)
        self.interfaces = [
            CarInterface(profile, h, self.fleet.drive[h.index], np.random.default_rng(rng.integers(2**63)), dt)
            for h in self.fleet.handles
        ]
        # Until its first command arrives, each car holds the wheel speed it was placed
        # with (a car already driving), rather than braking towards a zero command.
        model = self.model.ptr
        for h in self.fleet.handles:
            for actuator in h.actuator_ids[2:]:
                joint = model.actuator_trnid[actuator, 0]
                self.data.ctrl[actuator] = self.data.qvel[model.jnt_dofadr[joint]]

    def send_command(self, index: int, steering, throttle) -> tuple[float, float]:
        """Send car `index` a command computed now; it reaches the wheels through its interface."""
        return self.interfaces[index].submit(float(self.data.time), steering, throttle)

    def predicted_states(self, states: list[CarState], horizon_s: float) -> list[CarState]:
        """Each of `states` (any cars, in any order) where it will be `horizon_s` from now, with its
        in-flight commands (world/prediction.py)."""
        if horizon_s <= 0:
            return states
        now = float(self.data.time)
        predicted = []
        for state in states:
            interface = self.interfaces[state.index]
            current, target, flight = interface.steering_schedule(now)
            x, y, yaw, rate = rollout_pose(
                state.x_m,
                state.y_m,
                state.yaw_rad,
                state.speed_mps,
                current,
                target,
                flight,
                horizon_s,
                interface.drive.wheelbase_m,
                interface.profile.servo_slew_rad_s,
            )
            predicted.append(with_pose(self.track, state, x, y, yaw, rate))
        return predicted

    def step(self, nstep: int = 1) -> None:
        """Advance `nstep` physics steps; contacts made at any of them are kept for `contacts()`.

        The control step is split where a command takes effect or a servo ramp ends
        (whole physics steps: an event acts at the first step starting at or after
        it), so the physics between events runs in one MuJoCo call.
        """
        self._touched = set()
        self._cache_key = None
        model, data = self.model.ptr, self.data.ptr
        dt = model.opt.timestep
        watch = self.contact_watch.in_reach(data, nstep * dt)
        # dm_control's legacy step, bit for bit (tests/test_world_interface.py), in fewer MuJoCo
        # calls; its invalid-state check once per control step, without its context manager.
        warnings_before = self._warnings.tolist()
        if watch:
            self._step_watched(nstep)
        else:
            self._step_chunks(nstep, dt)
        if self._warnings.tolist() != warnings_before:
            self._report_new_warnings(warnings_before)

    def _report_new_warnings(self, before: list[int]) -> None:
        """What dm_control's `check_invalid_state` does on exit: raise (or log) MuJoCo's new warnings."""
        counts = self._warnings.tolist()
        new = [name for name, b, a in zip(mujoco.mjtWarning.__members__, before, counts) if a > b]
        if not new:
            return
        message = f"Physics state is invalid. Warning(s) raised: {', '.join(new)}"
        if self._warnings_cause_exception:
            raise PhysicsError(message)
        logging.warning(message)

    def _apply_due(self, now: float) -> float:
        """Apply what every car's interface has due at a physics step starting at `now`; the next event (s)."""
        next_event = math.inf
        data = self.data.ptr
        for interface in self.interfaces:
            interface.apply_due(data, now)
            next_event = min(next_event, interface.next_event_s())
        return next_event

    def _reuses_first_half(self) -> bool:
        """Whether a step starts with `mj_step2`, reusing the `mj_step1` that ended the last one:
        dm_control's legacy step does, except with RK4, whose first half it only recomputes after."""
        return bool(self.legacy_step) and self.model.ptr.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4

    def _step_chunks(self, nstep: int, dt: float) -> None:
        """Physics from event to event, one MuJoCo call per chunk.

        dm_control's legacy step (`mj_step2`, then `mj_step` for the rest, then `mj_step1` so
        positions and contacts describe the new state) per chunk would run one `mj_step1` too
        many at every event inside the step: a command or a servo ramp written between one
        step's halves acts as it would before a whole `mj_step`, because `mj_step1` reads
        neither `ctrl` nor `act`. So the first half is finished once, the chunks run whole
        steps, and the new state's first half is computed once at the end (tests pin this
        to dm_control's own step bit for bit).
        """
        model, data = self.model.ptr, self.data.ptr
        legacy, first = self.legacy_step, self._first_half_reused
        remaining = nstep
        while remaining:
            now = data.time
            next_event = self._apply_due(now)
            if next_event == math.inf:
                chunk = remaining
            else:
                chunk = min(remaining, max(1, math.ceil((next_event - now) / dt - 1e-6)))
            if first:
                mujoco.mj_step2(model, data)  # the step whose first half ended the last step
                if chunk > 1:
                    mujoco.mj_step(model, data, chunk - 1)
            else:
                mujoco.mj_step(model, data, chunk)
            first = False
            remaining -= chunk
        if legacy:
            mujoco.mj_step1(model, data)

    def _step_watched(self, nstep: int) -> None:
        """One physics step at a time, its contacts kept: a car near another can touch it and bounce
        clear within a control step, so every touch is seen.

        As `_step_chunks`, whole `mj_step`s between the first step's second half and the new
        state's first half. After an `mj_step` MuJoCo's contacts are those of the state the step
        started from, so the step's states 1..nstep are read once each, as dm_control's legacy
        step would read them with an `mj_step1` after every physics step, but with one in all.
        """
        model, data = self.model.ptr, self.data.ptr
        legacy, split = self.legacy_step, self._first_half_reused
        touched, contacts = self._touched, self.fleet.contacts
        for k in range(nstep):
            self._apply_due(data.time)
            if k == 0 and split:
                mujoco.mj_step2(model, data)  # the contacts are still those seen at the last step's end
                continue
            mujoco.mj_step(model, data)
            if k or not legacy:
                touched.update(contacts(data))
        if legacy:
            mujoco.mj_step1(model, data)  # its contacts join the touched ones in `contacts()`

    def reset(self, keyframe_id=None) -> None:
        self._touched = set()
        self._cache_key = None
        # Read once an episode rather than at every step (the model's options are a new wrapper
        # at each read): a change of integrator takes effect at the next reset.
        self._first_half_reused = self._reuses_first_half()
        self.interfaces = []  # commands of a previous episode never reach this one
        super().reset(keyframe_id)

    @property
    def n_cars(self) -> int:
        return self.fleet.n_cars

    def set_drive_train(self, index: int, drive: DriveTrainConfig) -> None:
        """Per-car command mapping (domain randomisation changes trim and motor gain)."""
        self.fleet.drive[index] = drive

    def car_state(self, index: int) -> CarState:
        return self.fleet.state(self.data.ptr, index)

    def _this_state(self) -> dict[str, list]:
        """What was read at the current physical state, recognised by its time, qpos and qvel, so a
        state set by hand (a reset, a placed car) is never served stale; emptied at every step."""
        data = self.data.ptr
        key = (data.time, data.qpos.tobytes(), data.qvel.tobytes())
        if key != self._cache_key:
            self._cache_key, self._cache = key, {}
        return self._cache

    def car_states(self) -> list[CarState]:
        """Every car's state now. A task asks two or three times per control step (its update, the
        observation, the drivers): computed once per physical state (`_this_state`)."""
        cache = self._this_state()
        if "states" not in cache:
            cache["states"] = self.fleet.states(self.data.ptr)
        return list(cache["states"])

    def contacts(self) -> list[tuple[int, int]]:
        """Pairs in contact now or at any physics step of the last `step` call.

        (car, car), or (car, -2) for a car touching a non-floor object. Brief touches
        inside a control step count: see world/contact_watch.py. Computed once per
        physical state, as `car_states`.
        """
        cache = self._this_state()
        if "contacts" not in cache:
            cache["contacts"] = sorted(self._touched.union(self.fleet.contacts(self.data.ptr)))
        return list(cache["contacts"])

    def car_qpos(self, index: int) -> np.ndarray:
        h = self.fleet.handles[index]
        return self.data.qpos[h.qpos_adr : h.qpos_adr + 7].copy()

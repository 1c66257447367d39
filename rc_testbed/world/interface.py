"""The vehicle interface: what happens between a camera frame and the wheels of a real RC car.

A command computed from a frame reaches the wheels through a chain of parts, each
modelled here (sources of every default in assets/rc_car/README.md):

  frame age      the camera free-runs at `camera_fps`; the 25 Hz loop takes the newest
                 frame, whose mid-exposure lies `readout_s` plus U[0, 1/fps) in the past
  compute        policy inference, `compute_s` +- U(`compute_jitter_s`)
  transport      host to the PWM generator, `transport_s`
  PWM update     servo and ESC see a new pulse width only at the next pulse of the
                 `pwm_hz` train, whose phase is drawn once per car and episode
  servo slew     the steering angle moves towards its new target at most at
                 `servo_slew_rad_s` (virtual bicycle angle), as a hobby servo's speed rating
  ESC            forward/brake/reverse logic of hobby ESCs: a negative command while
                 driving brakes; reverse engages only after the stick returned to
                 neutral (the "double tap")

The simulator renders a frame of the state at the observation time t. Because the
world's dynamics do not depend on the clock, a frame that is `a` old followed by a
further delay `d` drives the same closed loop as a fresh frame followed by `a + d`:
so every delay part adds up to one camera-to-wheel delay applied after t. The
closed loop cares about that total; `with_mean_delay` rescales it for sweeps.

Randomness (frame age, compute jitter, PWM phase) comes from a generator the task
derives from the episode's seed, never from the wall clock, so a seed gives the same
trajectory on any machine.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from rc_testbed.world.commands import DriveTrainConfig, ackermann_angles, validate_command, wheel_speed_rad_s

if TYPE_CHECKING:
    import mujoco

    from rc_testbed.world.scene import CarHandles

# The steering servos' ctrlrange (rc_car.xml) caps a wheel's set-point rate at 100 rad/s; the
# inner wheel turns up to ~1.3x the virtual angle, so faster finite servos would be clipped.
MAX_FINITE_SLEW_RAD_S = 75.0


@dataclass(frozen=True)
class InterfaceProfile:
    """One camera-to-wheel chain. Times in seconds, rates in Hz or rad/s; 0 or inf turns a part off."""

    name: str = "paper"
    camera_fps: float = 80.0  # free-running camera; 0: the frame is taken at the observation time
    readout_s: float = 0.008  # mid-exposure to the frame in memory
    compute_s: float = 0.012  # policy inference on the car's computer
    compute_jitter_s: float = 0.003  # +- uniform around compute_s
    transport_s: float = 0.002  # host to PWM generator
    pwm_hz: float = 50.0  # servo/ESC pulse rate; 0: a command takes effect when it arrives
    servo_slew_rad_s: float = 5.0  # virtual steering angle rate limit; inf: instant
    esc_double_tap_reverse: bool = True  # False: a negative command brakes, then reverses, at once
    esc_neutral_band: float = 0.05  # |throttle| below this is neutral to the ESC

    def __post_init__(self) -> None:
        if self.servo_slew_rad_s is None:  # JSON has no infinity: null stands for an instant servo
            object.__setattr__(self, "servo_slew_rad_s", math.inf)
        for field in ("camera_fps", "readout_s", "compute_s", "compute_jitter_s", "transport_s", "pwm_hz"):
            value = getattr(self, field)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"interface {self.name!r}: {field} must be a finite number >= 0, got {value!r}")
        if self.compute_jitter_s > self.compute_s:
            raise ValueError(f"interface {self.name!r}: compute_jitter_s ({self.compute_jitter_s}) exceeds compute_s")
        if not (0 < self.servo_slew_rad_s <= MAX_FINITE_SLEW_RAD_S or math.isinf(self.servo_slew_rad_s)):
            raise ValueError(
                f"interface {self.name!r}: servo_slew_rad_s must be in (0, {MAX_FINITE_SLEW_RAD_S}] "
                f"rad/s or inf (instant), got {self.servo_slew_rad_s}"
            )
        if not 0 <= self.esc_neutral_band < 1:
            raise ValueError(f"interface {self.name!r}: esc_neutral_band must be in [0, 1)")

    @property
    def frame_period_s(self) -> float:
        return 1.0 / self.camera_fps if self.camera_fps > 0 else 0.0

    @property
    def pwm_period_s(self) -> float:
        return 1.0 / self.pwm_hz if self.pwm_hz > 0 else 0.0

    def mean_delay_s(self) -> float:
        """Mean camera-to-wheel delay (s): frame age + compute + transport + the wait for a PWM pulse.

        The simulator adds the wait for the next 2 ms physics step (1 ms on average) on top.
        """
        frame_age = self.readout_s + 0.5 * self.frame_period_s
        return frame_age + self.compute_s + self.transport_s + 0.5 * self.pwm_period_s

    def with_mean_delay(self, total_s: float) -> InterfaceProfile:
        """The same chain with every delay part scaled so the mean total is `total_s`.

        The actuator models (slew, ESC) and the jitter's shape stay; 0 removes every delay.
        """
        if not (math.isfinite(total_s) and total_s >= 0):
            raise ValueError(f"mean delay must be a finite number >= 0 s, got {total_s!r}")
        mean = self.mean_delay_s()
        if total_s == 0:
            return dataclasses.replace(
                self, camera_fps=0.0, readout_s=0.0, compute_s=0.0, compute_jitter_s=0.0, transport_s=0.0, pwm_hz=0.0
            )
        if mean == 0:
            # No part to scale: the whole delay becomes transport.
            return dataclasses.replace(self, transport_s=total_s)
        k = total_s / mean
        return dataclasses.replace(
            self,
            camera_fps=self.camera_fps / k,
            readout_s=self.readout_s * k,
            compute_s=self.compute_s * k,
            compute_jitter_s=self.compute_jitter_s * k,
            transport_s=self.transport_s * k,
            pwm_hz=self.pwm_hz / k,
        )

    def scaled(self, delay_scale: float = 1.0, slew_scale: float = 1.0) -> InterfaceProfile:
        """Domain randomisation of the chain: delays times `delay_scale`, servo speed times `slew_scale`."""
        profile = self.with_mean_delay(self.mean_delay_s() * delay_scale)
        return dataclasses.replace(profile, servo_slew_rad_s=self.servo_slew_rad_s * slew_scale)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values (an instant servo's infinite rate is null)."""
        d = asdict(self)
        if math.isinf(d["servo_slew_rad_s"]):
            d["servo_slew_rad_s"] = None
        return d


# The OP-CAS car: 80 FPS camera, a Jetson TX2, a 50 Hz hobby servo and ESC (README of assets/rc_car).
PAPER = InterfaceProfile()
# No delay, instant steering, an ESC that reverses at once: the simulator's idealisation, named as such.
IDEAL = InterfaceProfile(
    name="ideal",
    camera_fps=0.0,
    readout_s=0.0,
    compute_s=0.0,
    compute_jitter_s=0.0,
    transport_s=0.0,
    pwm_hz=0.0,
    servo_slew_rad_s=math.inf,
    esc_double_tap_reverse=False,
)
PROFILES = {"paper": PAPER, "ideal": IDEAL}
DEFAULT_PROFILE = "paper"


def get_profile(value: InterfaceProfile | str | dict[str, Any], mean_delay_s: float | None = None) -> InterfaceProfile:
    """A profile from a name, a dict ({"base": name, **fields}) or a profile; then the delay override."""
    if isinstance(value, InterfaceProfile):
        profile = value
    elif isinstance(value, str):
        if value not in PROFILES:
            raise ValueError(f"unknown vehicle interface {value!r}; profiles are {sorted(PROFILES)}")
        profile = PROFILES[value]
    elif isinstance(value, dict):
        fields = dict(value)
        base = get_profile(fields.pop("base", fields.get("name", DEFAULT_PROFILE)))
        known = {f.name for f in dataclasses.fields(InterfaceProfile)}
        unknown = sorted(set(fields) - known)
        if unknown:
            raise ValueError(f"unknown vehicle interface field(s) {unknown}; valid: {sorted(known)} and 'base'")
        profile = dataclasses.replace(base, **fields)
    else:
        raise ValueError(f"interface must be a profile name {sorted(PROFILES)}, a dict or a profile, got {value!r}")
    return profile if mean_delay_s is None else profile.with_mean_delay(mean_delay_s)


# ----- pure parts ----------------------------------------------------------------
def draw_delay_s(profile: InterfaceProfile, rng: np.random.Generator) -> float:
    """Frame age + compute + transport of one command (s), before the wait for a PWM pulse."""
    # `random()` scaled as `uniform(low, high)` does it (low + (high - low) * u): the same draws, bit
    # for bit, at a third of the cost of a call per car per step.
    age = profile.readout_s + (profile.frame_period_s * rng.random() if profile.camera_fps > 0 else 0.0)
    jitter = (-1.0 + 2.0 * rng.random()) * profile.compute_jitter_s if profile.compute_jitter_s > 0 else 0.0
    return age + profile.compute_s + jitter + profile.transport_s


def next_pulse_s(ready_s: float, phase_s: float, period_s: float) -> float:
    """The first PWM pulse at or after `ready_s` of a train with `period_s` and `phase_s` (0 period: ready_s)."""
    if period_s <= 0:
        return ready_s
    k = math.ceil((ready_s - phase_s) / period_s - 1e-9)
    return phase_s + k * period_s


def esc_output(throttle: float, moving_forward_state: str, neutral_band: float, double_tap: bool) -> tuple[float, str]:
    """Hobby ESC logic: (throttle the motor gets, next state) for one new pulse width.

    States: "forward" (driving, or stopped after driving), "brake" (a negative stick
    while in forward), "armed" (neutral after a brake: the next negative stick
    reverses), "reverse". Braking commands a wheel speed of 0 (the motor brakes with
    up to its stall torque until the car stops), never a reverse speed.
    """
    if not double_tap:
        return throttle, "forward"
    state = moving_forward_state
    if throttle > neutral_band:
        return throttle, "forward"
    if throttle >= -neutral_band:  # neutral
        return 0.0, "armed" if state in ("brake", "armed") else ("reverse" if state == "reverse" else "forward")
    if state in ("armed", "reverse"):
        return throttle, "reverse"
    return 0.0, "brake"


def ramp_steps(from_rad: float, to_rad: float, rate_rad_s: float, dt_s: float) -> int:
    """Physics steps a slew-limited ramp takes (at least 1; 0 for an instant servo)."""
    if math.isinf(rate_rad_s):
        return 0
    return max(1, math.ceil(abs(to_rad - from_rad) / (rate_rad_s * dt_s) - 1e-9))


# ----- the per-car shell -------------------------------------------------------------
class CarInterface:
    """One car's pending commands, servo ramp and ESC state; writes the car's actuators in MjData.

    The steering servos are integrated-velocity actuators: `act` is each front wheel's
    angle set-point and `ctrl` its rate, so a ramp is one rate held for whole physics
    steps, with no Python in between.
    """

    def __init__(
        self,
        profile: InterfaceProfile,
        handles: CarHandles,
        drive: DriveTrainConfig,
        rng: np.random.Generator,
        dt_s: float,
    ) -> None:
        self.profile, self.handles, self.drive, self.rng, self.dt_s = profile, handles, drive, rng, dt_s
        self.pwm_phase_s = float(rng.uniform(0.0, profile.pwm_period_s)) if profile.pwm_hz > 0 else 0.0
        self.pending: deque[tuple[float, float, float]] = deque()  # (takes effect at, steering, throttle)
        self.esc_state = "forward"
        self.steer_rad = 0.0  # virtual angle the servo is heading to
        self.ramp_end_s = math.inf
        self._last_due_s = -math.inf

    def submit(self, now_s: float, steering: npt.ArrayLike, throttle: npt.ArrayLike) -> tuple[float, float]:
        """Send a command computed from the frame of time `now_s`; returns the clipped command."""
        steering, throttle = validate_command(steering, throttle, car=f"car{self.handles.index}")
        ready = now_s + draw_delay_s(self.profile, self.rng)
        due = next_pulse_s(ready, self.pwm_phase_s, self.profile.pwm_period_s)
        due = max(due, self._last_due_s)  # a later command never overtakes an earlier one
        self._last_due_s = due
        self.pending.append((due, steering, throttle))
        return steering, throttle

    def next_event_s(self) -> float:
        return min(self.pending[0][0] if self.pending else math.inf, self.ramp_end_s)

    def apply_due(self, data: mujoco.MjData, now_s: float) -> None:
        """Apply what is due at a physics step starting at `now_s`: arrived commands, a finished ramp."""
        eps = 1e-9
        if self.ramp_end_s <= now_s + eps:
            self._set_steering(data, self.steer_rad)
        command = None
        while self.pending and self.pending[0][0] <= now_s + eps:
            command = self.pending.popleft()
        if command is None:
            return
        _, steering, throttle = command
        drive_throttle, self.esc_state = esc_output(
            throttle, self.esc_state, self.profile.esc_neutral_band, self.profile.esc_double_tap_reverse
        )
        wheel_speed = wheel_speed_rad_s(drive_throttle, self.drive)
        ctrl = data.ctrl
        for actuator in self.handles.actuator_ids[2:]:
            ctrl[actuator] = wheel_speed
        target = steering * self.drive.max_steer_rad + self.drive.steering_trim_rad
        origin = self._current_virtual(now_s)
        steps = ramp_steps(origin, target, self.profile.servo_slew_rad_s, self.dt_s)
        self.steer_rad = target
        if steps == 0:
            self._set_steering(data, target)
            return
        left, right = ackermann_angles(target, self.drive.wheelbase_m, self.drive.track_width_m)
        act = self.handles.steer_act_adr
        span = steps * self.dt_s
        data.ctrl[self.handles.actuator_ids[0]] = (left - data.act[act[0]]) / span
        data.ctrl[self.handles.actuator_ids[1]] = (right - data.act[act[1]]) / span
        self._ramp_from = (now_s, origin, target, span)
        self.ramp_end_s = now_s + span

    def steering_schedule(self, now_s: float) -> tuple[float, float, list[tuple[float, float]]]:
        """(virtual angle now, where the servo is heading, [(s from now, target)] still in flight)."""
        drive = self.drive
        flight = [(due - now_s, st * drive.max_steer_rad + drive.steering_trim_rad) for due, st, _ in self.pending]
        return self._current_virtual(now_s), self.steer_rad, flight

    def _current_virtual(self, now_s: float) -> float:
        if self.ramp_end_s == math.inf:
            return self.steer_rad
        start, origin, target, span = self._ramp_from
        return origin + (target - origin) * min(1.0, (now_s - start) / span)

    def _set_steering(self, data: mujoco.MjData, virtual_rad: float) -> None:
        left, right = ackermann_angles(virtual_rad, self.drive.wheelbase_m, self.drive.track_width_m)
        act = self.handles.steer_act_adr
        data.act[act[0]], data.act[act[1]] = left, right
        ctrl, ids = data.ctrl, self.handles.actuator_ids
        ctrl[ids[0]] = ctrl[ids[1]] = 0.0
        self.ramp_end_s = math.inf

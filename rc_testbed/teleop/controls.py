"""From what the person does to the command the car gets: pure functions, one tick (40 ms) at a time.

A tick's `Inputs` are what the window saw since the last tick: keys held, buttons
pressed (edges), a gamepad's sticks. `advance(state, inputs, config)` gives the next
`ControlState`: the command to send, whether the record button counts this frame,
and the session requests (erase, reset, quit). Nothing here knows about pygame or
the simulator, so every rule is tested with plain values.

Keyboard: a held arrow ramps the command towards its end stop (a key is all or
nothing, a ramp is how a thumb on a transmitter moves); released, steering returns to
centre and throttle to neutral. Gamepad: proportional, the stick's position is the
command, past a small dead zone; a stick outside its dead zone wins over the keys.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from rc_testbed.drivers.base import clip_unit

RECORD_MODES = ("hold", "toggle")
# Edge-triggered requests a tick may carry.
BUTTONS = ("record", "erase", "estop", "pause", "reset", "quit")
KEYS = ("left", "right", "up", "down")


@dataclass(frozen=True)
class ControlConfig:
    """How inputs become commands; saved with every human episode."""

    record_mode: str = "hold"  # hold: the paper's button, recording while held; toggle: press to start and stop
    tick_s: float = 0.04  # 25 Hz
    steer_rate_per_s: float = 4.0  # held key: centre to full lock in 0.25 s
    steer_return_per_s: float = 8.0  # released: back to centre in 0.125 s
    throttle_rate_per_s: float = 1.5  # held up / down: neutral to the end stop in 0.67 s (up) / 0.33 s (down)
    throttle_return_per_s: float = 3.0
    max_throttle: float = 0.6  # full up arrow: about 14 km/h of the car's 24 (a person's cruise, not a drag race)
    dead_zone: float = 0.08  # gamepad stick magnitude taken as centred
    erase_seconds: float = 3.0  # "erase": un-record this much of the latest driving

    def __post_init__(self):
        if self.record_mode not in RECORD_MODES:
            raise ValueError(f"record_mode must be one of {RECORD_MODES}, got {self.record_mode!r}")
        for name in (
            "tick_s",
            "steer_rate_per_s",
            "steer_return_per_s",
            "throttle_rate_per_s",
            "throttle_return_per_s",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 < self.max_throttle <= 1:
            raise ValueError(f"max_throttle must be in (0, 1], got {self.max_throttle!r}")
        if not 0 <= self.dead_zone < 1:
            raise ValueError(f"dead_zone must be in [0, 1), got {self.dead_zone!r}")
        if not self.erase_seconds > 0:
            raise ValueError(f"erase_seconds must be > 0, got {self.erase_seconds!r}")


@dataclass(frozen=True)
class Inputs:
    """What one tick saw. Axes are None without a gamepad; steer_axis +1 = stick right, throttle_axis +1 = forward."""

    held: frozenset[str] = frozenset()  # KEYS held at the end of the tick
    pressed: frozenset[str] = frozenset()  # BUTTONS pressed during the tick
    record_held: bool = False  # the record button is down (hold mode records while it is)
    steer_axis: float | None = None
    throttle_axis: float | None = None

    def __post_init__(self):
        unknown = (set(self.held) - set(KEYS)) | (set(self.pressed) - set(BUTTONS))
        if unknown:
            raise ValueError(f"unknown keys or buttons {sorted(unknown)}; keys are {KEYS}, buttons {BUTTONS}")


@dataclass(frozen=True)
class ControlState:
    """The controls after a tick. steering +1 = full left lock (the track tasks' convention)."""

    steering: float = 0.0
    throttle: float = 0.0
    recording: bool = False  # the record button, as the mode reads it
    toggled_on: bool = False  # toggle mode's latch
    estopped: bool = False  # latched neutral until e-stop is pressed again or the car is reset
    paused: bool = False
    erase: bool = False  # this tick asks to un-record the last erase_seconds
    reset: bool = False  # this tick asks for a new start (a new segment)
    quit: bool = False

    @property
    def command(self) -> tuple[float, float]:
        """What goes to the car: neutral while e-stopped."""
        return (0.0, 0.0) if self.estopped else (self.steering, self.throttle)

    @property
    def gate(self) -> bool:
        """This frame is a training label: recording, driving, not stopped."""
        return self.recording and not self.estopped and not self.paused


def ramp(value: float, target: float, rate_per_s: float, dt_s: float) -> float:
    """`value` moved towards `target` by at most rate * dt."""
    step = rate_per_s * dt_s
    return target if abs(target - value) <= step else value + math.copysign(step, target - value)


def stick(value: float | None, dead_zone: float) -> float | None:
    """A stick reading rescaled past its dead zone to [-1, 1]; None when centred (or no gamepad)."""
    if value is None or not math.isfinite(value) or abs(value) <= dead_zone:
        return None
    magnitude = (min(abs(value), 1.0) - dead_zone) / (1.0 - dead_zone)
    return math.copysign(magnitude, value)


def advance(state: ControlState, inputs: Inputs, config: ControlConfig) -> ControlState:
    """The controls one tick later."""
    pressed = inputs.pressed
    estopped = state.estopped != ("estop" in pressed)  # e-stop toggles; a reset clears it (below)
    paused = state.paused != ("pause" in pressed)
    toggled_on = state.toggled_on != ("record" in pressed and config.record_mode == "toggle")
    recording = toggled_on if config.record_mode == "toggle" else inputs.record_held
    reset = "reset" in pressed
    if reset:
        estopped = False
    dt = config.tick_s

    steer_key = ("left" in inputs.held) - ("right" in inputs.held)  # +1 = left
    steer_stick = stick(inputs.steer_axis, config.dead_zone)
    if steer_stick is not None:
        steering = -steer_stick  # stick right steers right: negative in the car's convention
    elif steer_key:
        steering = ramp(state.steering, float(steer_key), config.steer_rate_per_s, dt)
    else:
        steering = ramp(state.steering, 0.0, config.steer_return_per_s, dt)

    throttle_key = ("up" in inputs.held) - ("down" in inputs.held)
    throttle_stick = stick(inputs.throttle_axis, config.dead_zone)
    if throttle_stick is not None:
        throttle = throttle_stick * (config.max_throttle if throttle_stick > 0 else 1.0)
    elif throttle_key:
        target = config.max_throttle if throttle_key > 0 else -1.0
        throttle = ramp(state.throttle, target, config.throttle_rate_per_s, dt)
    else:
        throttle = ramp(state.throttle, 0.0, config.throttle_return_per_s, dt)

    if estopped or reset:
        steering, throttle = 0.0, 0.0  # nothing carried over: the ramp starts again from neutral
    return replace(
        state,
        steering=clip_unit(steering),
        throttle=clip_unit(throttle),
        recording=recording,
        toggled_on=toggled_on,
        estopped=estopped,
        paused=paused,
        erase="erase" in pressed,
        reset=reset,
        quit="quit" in pressed,
    )

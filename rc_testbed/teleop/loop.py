"""The 25 Hz loop: read the hands, send the command, step the car, draw, keep time.

Each tick is one control step (40 ms of simulated time); with `pace` it also takes
40 ms of wall time, so the car feels as fast as it is. A tick that runs late is not
made up later (the person sees the car where it is, never a burst of catch-up steps);
late ticks are counted. `LoopTimes` splits each tick's work into the simulation
(physics and the fisheye, inside the environment's step), the chase view's rendering,
and the rest (inputs, controls, recording, drawing): the teleop bench's figure.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from rc_testbed import interrupts
from rc_testbed.teleop.controls import ControlConfig, ControlState, Inputs, advance
from rc_testbed.teleop.session import TeleopSession
from rc_testbed.teleop.window import CHASE_SIZE


@dataclass
class LoopTimes:
    """Seconds spent per part of the loop, summed over ticks."""

    ticks: int = 0
    late_ticks: int = 0  # ticks whose work took longer than the tick (paced runs only)
    simulation_s: float = 0.0  # environment steps: physics, vehicle interface, fisheye
    render_s: float = 0.0  # the chase view
    other_s: float = 0.0  # everything else: inputs, controls, recording, drawing
    per_tick_other_ms: list[float] = field(default_factory=list)

    def summary(self) -> dict:
        n = max(self.ticks, 1)
        return {
            "ticks": self.ticks,
            "late_ticks": self.late_ticks,
            "simulation_ms_per_tick": 1000 * self.simulation_s / n,
            "render_ms_per_tick": 1000 * self.render_s / n,
            "other_ms_per_tick": 1000 * self.other_s / n,
        }


class InputSource(Protocol):
    """What `drive` reads once per tick: PygameInputs, or a script (the bench)."""

    def poll(self) -> Inputs: ...


def drive(
    session: TeleopSession,
    inputs: InputSource,
    window=None,
    *,
    controls: ControlConfig,
    pace: bool = True,
    before_tick: Callable[[int], None] | None = None,
    help_text: str = "",
) -> tuple[ControlState, LoopTimes]:
    """Run ticks until the session's time is up or the person quits; returns the last controls and the times."""
    state = ControlState()
    times = LoopTimes()
    tick_s = controls.tick_s
    deadline = time.perf_counter()
    tick = 0
    while not session.done:
        interrupts.raise_if_requested()  # a Ctrl-C a destructor swallowed
        if before_tick is not None:
            before_tick(tick)
        start = time.perf_counter()
        state = advance(state, inputs.poll(), controls)
        if state.quit:
            break
        if state.reset:
            session.restart()
        if state.erase:
            session.erase()
        simulated = 0.0
        if not state.paused:
            t0 = time.perf_counter()
            session.step(state)
            simulated = time.perf_counter() - t0
        rendered = 0.0
        if window is not None:
            t0 = time.perf_counter()
            chase = session.chase_image(*CHASE_SIZE)
            rendered = time.perf_counter() - t0
            window.draw(session.view(state), chase, paused=state.paused, estopped=state.estopped, help_text=help_text)
        elapsed = time.perf_counter() - start
        times.ticks += 1
        times.simulation_s += simulated
        times.render_s += rendered
        other = elapsed - simulated - rendered
        times.other_s += other
        times.per_tick_other_ms.append(1000 * other)
        tick += 1
        if pace:
            deadline += tick_s
            wait = deadline - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            else:
                times.late_ticks += 1
                deadline = time.perf_counter()  # no catch-up burst
    return state, times

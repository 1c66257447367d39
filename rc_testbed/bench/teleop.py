"""Teleop loop cost: how much of the 40 ms tick goes outside physics and rendering (target: under 10 ms).

A scripted hand (throttle held, steering swept, the record button pressed now and
then) drives `lane_keep` through the real loop and window code on SDL's dummy video
driver (nothing appears on screen; the drawing is done all the same), unpaced. The
loop splits each tick into the environment step (physics, vehicle interface,
fisheye), the chase view's rendering, and the rest (inputs, controls, recording,
drawing the window): the last one is the teleop code's own cost.
"""

from __future__ import annotations

import os

import numpy as np

from rc_testbed.bench import Figure


class _ScriptedHand:
    """Inputs of a person lapping: throttle held, steering swept left and right, recording every other second."""

    def __init__(self):
        self.tick = 0

    def poll(self):
        from rc_testbed.teleop.controls import Inputs

        phase = (self.tick // 25) % 4
        held = {"up", "left" if phase == 1 else "right" if phase == 3 else "up"}
        self.tick += 1
        return Inputs(held=frozenset(held), record_held=phase % 2 == 1)


def run(quick: bool = False) -> list[Figure]:
    from rc_testbed.collect.episode import CollectConfig
    from rc_testbed.teleop.loop import drive
    from rc_testbed.teleop.session import TeleopConfig, TeleopSession
    from rc_testbed.teleop.window import TeleopUnavailable, TeleopWindow, import_pygame

    try:
        pg = import_pygame()
    except TeleopUnavailable:
        return []  # the teleop extra is not installed: nothing to measure
    os.environ["SDL_VIDEODRIVER"] = "dummy"  # draw for real, show nothing

    ticks = 100 if quick else 500
    config = TeleopConfig(task="lane_keep", seconds=ticks * 0.04)
    window = TeleopWindow(pg)
    session = TeleopSession(config, CollectConfig(randomization=False), 0)
    try:
        _, times = drive(session, _ScriptedHand(), window, controls=config.controls, pace=False)
    finally:
        session.close()
        window.close()
    summary = times.summary()
    other = np.array(times.per_tick_other_ms[5:])  # the first ticks allocate surfaces and fonts
    note = f"{times.ticks} unpaced ticks of lane_keep, 160 px fisheye, window on SDL's dummy driver"
    return [
        Figure(
            "teleop.simulation_ms_per_tick", summary["simulation_ms_per_tick"], "ms", "physics + fisheye (env.step)"
        ),
        Figure("teleop.chase_render_ms_per_tick", summary["render_ms_per_tick"], "ms", "427x320 chase view"),
        Figure("teleop.other_ms_per_tick", float(other.mean()), "ms", f"{note}; target < 10 of the 40 ms"),
        Figure("teleop.other_ms_p95", float(np.percentile(other, 95)), "ms", "95th percentile of the same ticks"),
        Figure(
            "teleop.headroom_fraction",
            1.0 - (summary["simulation_ms_per_tick"] + summary["render_ms_per_tick"] + float(other.mean())) / 40.0,
            "fraction",
            "of the 40 ms tick left idle at 25 Hz (negative: slower than real time)",
        ),
    ]

"""Test-only harness: step real physics at 25 Hz with scripted drivers and log everything.

Each control tick: read every car's state, ask each driver for a command,
apply the executed command, then take 20 physics steps of 2 ms, checking
contacts after every step (so a brush between two ticks is still seen).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import mujoco
import numpy as np

from rc_testbed.world.fleet import CarState, Fleet
from rc_testbed.world.scene import SceneConfig, build_model, pose_on_track, set_car_pose
from rc_testbed.world.track import TrackConfig

CONTROL_DT_S = 0.04
PARK_XY = ((0.0, 0.0), (0.0, 1.0), (0.0, -1.0))  # the infield, far from both lanes


@lru_cache(maxsize=4)
def scene(n_cars: int = 2, track: TrackConfig = TrackConfig()):
    """A compiled scene and its Fleet (cached: compiling costs ~0.7 s)."""
    model = build_model(SceneConfig(track=track, n_cars=n_cars))
    return model, Fleet(model, track)


@dataclass
class Log:
    """What happened, per tick (index t) and per car (index i)."""

    states: list[list[CarState]] = field(default_factory=list)  # [t][i]
    outputs: list[list] = field(default_factory=list)  # [t][i] DriverOutput, None for parked cars
    contacts: list[list[tuple[int, int]]] = field(default_factory=list)  # [t] union over substeps
    times_s: list[float] = field(default_factory=list)

    def series(self, car: int, attr: str) -> np.ndarray:
        return np.array([getattr(row[car], attr) for row in self.states])

    def out(self, car: int, attr: str) -> np.ndarray:
        return np.array([getattr(row[car], attr) for row in self.outputs])


def run(drivers, starts, duration_s: float, seed: int = 0, track: TrackConfig = TrackConfig(), stop=None) -> Log:
    """Drive for `duration_s` seconds.

    drivers: one per car, or None to park that car in the infield.
    starts:  one (s_m, d_m, speed_mps) per car (ignored for parked cars).
    stop:    optional predicate(log) -> bool checked after each tick.
    """
    model, fleet = scene(len(drivers), track)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    rng = np.random.default_rng(seed)
    for i, (driver, start) in enumerate(zip(drivers, starts)):
        if driver is None:
            set_car_pose(model, data, i, *PARK_XY[i], 0.0)
            continue
        s, d, v = start
        set_car_pose(model, data, i, *pose_on_track(track, s, d), speed_mps=v)
        driver.reset(np.random.default_rng(rng.integers(2**32)))
    mujoco.mj_forward(model, data)
    log = Log()
    for tick in range(int(round(duration_s / CONTROL_DT_S))):
        t = tick * CONTROL_DT_S
        states = fleet.states(data)
        outputs = []
        for i, driver in enumerate(drivers):
            if driver is None:
                fleet.apply(data, i, 0.0, 0.0)
                outputs.append(None)
                continue
            others = [st for j, st in enumerate(states) if j != i and drivers[j] is not None]
            out = driver.act(states[i], others, t)
            fleet.apply(data, i, out.steering, out.throttle)
            outputs.append(out)
        contacts = set()
        for _ in range(int(round(CONTROL_DT_S / model.opt.timestep))):
            mujoco.mj_step(model, data)
            contacts.update(fleet.contacts(data))
        log.states.append(states)
        log.outputs.append(outputs)
        log.contacts.append(sorted(contacts))
        log.times_s.append(t)
        if stop is not None and stop(log):
            break
    return log

"""Physics speed of the two-car scene: steps per second and the real-time factor."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from rc_testbed.bench import Figure
from rc_testbed.world import names
from rc_testbed.world.fleet import Fleet
from rc_testbed.world.scene import SceneConfig, build_model


def run(quick: bool = False) -> list[Figure]:
    config = SceneConfig(n_cars=2)
    model = build_model(config)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(names.HOME_KEY).id)
    fleet = Fleet(model, config.track)
    rng = np.random.default_rng(0)
    controls = 100 if quick else 500  # 25 Hz control steps of 20 physics steps each
    # Baseline in the same run: raw mj_step with constant controls (no Python per control step).
    start = time.perf_counter()
    mujoco.mj_step(model, data, nstep=controls * 20)
    raw_rate = controls * 20 / (time.perf_counter() - start)

    mujoco.mj_resetDataKeyframe(model, data, model.key(names.HOME_KEY).id)
    start = time.perf_counter()
    for _ in range(controls):
        for car in range(fleet.n_cars):
            fleet.apply(data, car, *rng.uniform(-1, 1, 2))
        mujoco.mj_step(model, data, nstep=20)
    elapsed = time.perf_counter() - start
    steps_per_s = controls * 20 / elapsed
    sim_seconds = controls * 20 * model.opt.timestep
    return [
        Figure("physics.two_car_steps_per_s", steps_per_s, "steps/s", "2 ms steps, commands at 25 Hz"),
        Figure("physics.two_car_real_time_factor", sim_seconds / elapsed, "x", "sim time / wall time"),
        Figure("physics.raw_mj_step_per_s", raw_rate, "steps/s", "baseline: mj_step alone, same run"),
    ]

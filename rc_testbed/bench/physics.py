"""Physics speed: raw MuJoCo against the task layer on the same model with the same commands.

Two kinds of figure:

- `physics.two_car_*`: the two-car scene stepped with random commands at 25 Hz
  (`Fleet.apply`, 20 physics steps each), against `mj_step` alone in the same run.
- `physics.task.<task>.*`: a task without pixels (the dm_control environment,
  observations, rewards, statuses, the contact watch, the vehicle interface, the
  scripted car) against raw `mj_step` on the task's own model driven by the same
  command sequence (applied at once, 20 physics steps per control step). Their ratio
  is what the task layer costs: 1.0 would be free. Rounds are interleaved and the
  median is kept (the machine is shared).
- `physics.task.lane_keep.no_task_work_fraction_of_raw`: the same, with the task's own
  work taken out (car states, progress, contacts, statuses, rewards, observations; the
  command still goes through the vehicle interface): the floor that dm_control's
  environment step and the interface's event split leave, in the same run.
- `physics.task.lane_keep.least_task_work_fraction_of_raw`: the floor's loop with the hooks
  doing the least an observation needs (the car's state and track projection, the contacts,
  the five observation arrays; no rewards, statuses or progress bookkeeping): the bound on a
  task through dm_control's step and this vehicle interface, in the same run.
- `physics.task.lane_keep.least_python_step_fraction_of_raw`: a hand-written loop on the
  same model doing only what any Python task must do each control step, and nothing a
  task of this project adds (no vehicle interface, rewards, statuses or dm_control):
  write the command, step, read the car's pose and speed, project it onto the track,
  read the contacts, build the five observation arrays and a `dm_env.TimeStep`. What it
  leaves below 1.0 bounds from above what any Python task layer on this physics can
  reach, in the same run.
"""

from __future__ import annotations

import math
import statistics
import time

import dm_env
import mujoco
import numpy as np

from rc_testbed.bench import Figure
from rc_testbed.world import names
from rc_testbed.world.fleet import CarState, Fleet
from rc_testbed.world.scene import SceneConfig, build_model, car_pose, forward_speed
from rc_testbed.world.track_point import pose_coordinates

TASKS = ("lane_keep", "lane_keep_two_cars", "overtake_straight")
SUBSTEPS = 20  # physics steps of 2 ms per 40 ms control step


def _scene_figures(controls: int) -> list[Figure]:
    config = SceneConfig(n_cars=2)
    model = build_model(config)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(names.HOME_KEY).id)
    fleet = Fleet(model, config.track)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    mujoco.mj_step(model, data, nstep=controls * SUBSTEPS)
    raw_rate = controls * SUBSTEPS / (time.perf_counter() - start)

    mujoco.mj_resetDataKeyframe(model, data, model.key(names.HOME_KEY).id)
    start = time.perf_counter()
    for _ in range(controls):
        for car in range(fleet.n_cars):
            fleet.apply(data, car, *rng.uniform(-1, 1, 2))
        mujoco.mj_step(model, data, nstep=SUBSTEPS)
    elapsed = time.perf_counter() - start
    sim_seconds = controls * SUBSTEPS * model.opt.timestep
    return [
        Figure(
            "physics.two_car_steps_per_s", controls * SUBSTEPS / elapsed, "steps/s", "2 ms steps, commands at 25 Hz"
        ),
        Figure("physics.two_car_real_time_factor", sim_seconds / elapsed, "x", "sim time / wall time"),
        Figure(
            "physics.raw_mj_step_per_s", raw_rate, "steps/s", "baseline: mj_step alone, constant controls, same run"
        ),
    ]


def _task_round(env, commands: np.ndarray) -> tuple[float, float]:
    """(task control steps/s, raw control steps/s) over the same commands, from the same start."""
    physics = env.physics
    env.reset()
    qpos, qvel = physics.data.qpos.copy(), physics.data.qvel.copy()
    start = time.perf_counter()
    for command in commands:
        if env.step(command).last():
            env.reset()
    task_rate = len(commands) / (time.perf_counter() - start)
    return task_rate, _raw_round(physics, commands, qpos, qvel)


def _restore(physics, qpos: np.ndarray, qvel: np.ndarray) -> None:
    """Put the task's model back at (qpos, qvel), everything else reset, for a raw loop to start from."""
    model, data = physics.model.ptr, physics.data.ptr
    mujoco.mj_resetData(model, data)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model, data)


def _bench_env(task: str):
    """The track task without pixels or a time limit, on the bench's fixed seed."""
    from rc_testbed import suite

    return suite.load("track", task, task_kwargs={"random": 0, "time_limit_s": 1e6})


def _commands(controls: int) -> np.ndarray:
    """Gentle random driving: steering around the lane, mostly forward throttle (cars meet on overtake_*)."""
    rng = np.random.default_rng(0)
    return np.column_stack([rng.uniform(-0.2, 0.2, controls), rng.uniform(0.1, 0.5, controls)])


def _raw_round(physics, commands: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> float:
    """Control steps/s of raw `mj_step` on the task's model from (qpos, qvel), the same commands."""
    model, data = physics.model.ptr, physics.data.ptr
    fleet = physics.fleet
    _restore(physics, qpos, qvel)
    start = time.perf_counter()
    for command in commands:
        # The acting car gets the command; any other car the same (a scripted car would cost Python).
        for car in range(fleet.n_cars):
            fleet.apply(data, car, float(command[0]), float(command[1]))
        mujoco.mj_step(model, data, nstep=SUBSTEPS)
    return len(commands) / (time.perf_counter() - start)


def _without_task_work(env) -> None:
    """Make the task's hooks do nothing but send the command through the vehicle interface."""
    task = env.task
    observation = {"speed": np.zeros(1)}
    task.before_step = lambda action, physics: physics.send_command(0, action[0], action[1])
    task.after_step = lambda physics: None
    task.get_observation = lambda physics: observation
    task.get_reward = lambda physics: 0.0
    task.get_termination = lambda physics: None


def _least_task_work(env) -> None:
    """Make the task's hooks do the least an observation needs, through the same dm_control step,
    vehicle interface and contact watch: the car's state (pose, speed, track projection), the
    contacts read, the five observation arrays; no rewards, statuses or progress bookkeeping."""
    task = env.task
    seen: dict[str, CarState] = {}

    def after_step(physics) -> None:
        seen["state"] = physics.fleet.state(physics.data.ptr, 0)
        physics.contacts()  # read, as a status would read them

    def get_observation(physics) -> dict[str, np.ndarray]:
        state = seen.get("state") or physics.fleet.state(physics.data.ptr, 0)
        return {
            "speed": np.array([state.speed_mps]),
            "pose": np.array([state.x_m, state.y_m, state.yaw_rad]),
            "progress": np.array([state.s_m]),
            "lateral_offset": np.array([state.lateral_m]),
            "heading_error": np.array([state.heading_error_rad]),
        }

    task.before_step = lambda action, physics: physics.send_command(0, action[0], action[1])
    task.after_step = after_step
    task.get_observation = get_observation
    task.get_reward = lambda physics: 0.0
    task.get_termination = lambda physics: None


HOOKS = {"task": None, "none": _without_task_work, "least": _least_task_work}


def _task_rounds(task: str, controls: int, rounds: int, hooks: str = "task") -> list[tuple[float, float]]:
    """(task, raw) control steps/s of each interleaved round; `hooks` "none": the floor, "least": the
    least task work (see above), "task": the task itself."""
    env = _bench_env(task)
    try:
        install = HOOKS[hooks]
        if install is not None:
            install(env)
        env.reset()
        env.step(np.array([0.0, 0.3]))  # first step allocates
        commands = _commands(controls)
        return [_task_round(env, commands) for _ in range(rounds)]
    finally:
        env.close()


def _task_figures(task: str, controls: int, rounds: int) -> list[Figure]:
    pairs = _task_rounds(task, controls, rounds)
    note = f"median of {rounds} interleaved rounds of {controls} control steps"
    return [
        Figure(
            f"physics.task.{task}.steps_per_s", statistics.median(p[0] for p in pairs), "steps/s", f"no pixels; {note}"
        ),
        Figure(
            f"physics.task.{task}.raw_steps_per_s",
            statistics.median(p[1] for p in pairs),
            "steps/s",
            "raw mj_step, same model and commands",
        ),
        Figure(
            f"physics.task.{task}.fraction_of_raw",
            statistics.median(p[0] / p[1] for p in pairs),
            "fraction",
            "task / raw per round; target >= 0.8",
        ),
    ]


def _floor_figures(task: str, controls: int, rounds: int) -> list[Figure]:
    floor = _task_rounds(task, controls, rounds, hooks="none")
    least = _task_rounds(task, controls, rounds, hooks="least")
    return [
        Figure(
            f"physics.task.{task}.no_task_work_fraction_of_raw",
            statistics.median(p[0] / p[1] for p in floor),
            "fraction",
            "the same without the task's own work: dm_control's step and the vehicle interface alone",
        ),
        Figure(
            f"physics.task.{task}.least_task_work_fraction_of_raw",
            statistics.median(p[0] / p[1] for p in least),
            "fraction",
            "the floor plus the least an observation needs (state, projection, contacts, 5 arrays)",
        ),
    ]


def _least_python_round(env, commands: np.ndarray) -> tuple[float, float]:
    """(control steps/s of the least a Python task step can do (module docstring), raw control
    steps/s), over the same commands from the task's start."""
    physics = env.physics
    env.reset()
    qpos, qvel = physics.data.qpos.copy(), physics.data.qvel.copy()
    model, data = physics.model.ptr, physics.data.ptr
    fleet, track = physics.fleet, physics.track
    car = fleet.handles[0]
    _restore(physics, qpos, qvel)
    progress, last_s = 0.0, None
    start = time.perf_counter()
    for command in commands:
        steering, throttle = command.tolist()
        fleet.apply(data, 0, steering, throttle)
        mujoco.mj_step(model, data, nstep=SUBSTEPS)
        x, y, yaw = car_pose(data, car)
        vx, vy = data.qvel[car.qvel_adr : car.qvel_adr + 2].tolist()
        s, d, heading_error, _ = pose_coordinates(track, x, y, yaw)
        progress += 0.0 if last_s is None else s - last_s
        last_s = s
        ncon = data.ncon
        _ = data.contact.geom[:ncon].tolist() if ncon else []
        observation = {
            "speed": np.array([forward_speed(vx, vy, yaw)]),
            "pose": np.array([x, y, yaw]),
            "progress": np.array([progress]),
            "lateral_offset": np.array([d]),
            "heading_error": np.array([heading_error]),
        }
        _ = dm_env.TimeStep(dm_env.StepType.MID, math.nan, 1.0, observation)
    least_rate = len(commands) / (time.perf_counter() - start)
    return least_rate, _raw_round(physics, commands, qpos, qvel)


def _least_python_figure(controls: int, rounds: int) -> Figure:
    env = _bench_env("lane_keep")
    try:
        env.reset()
        commands = _commands(controls)
        fractions = [least / raw for least, raw in (_least_python_round(env, commands) for _ in range(rounds))]
    finally:
        env.close()
    return Figure(
        "physics.task.lane_keep.least_python_step_fraction_of_raw",
        statistics.median(fractions),
        "fraction",
        "a bare Python step (pose, projection, contacts, 5 arrays, TimeStep) against raw: the bound on any task layer",
    )


def run(quick: bool = False) -> list[Figure]:
    # Quick still takes 5 rounds: with 3 the medians of the loop variants swapped order in 1 run of 10.
    controls, rounds = (300, 5) if quick else (500, 5)
    figures = _scene_figures(100 if quick else 500)
    for task in TASKS:
        figures += _task_figures(task, controls, rounds)
    figures += _floor_figures("lane_keep", controls, rounds)
    figures.append(_least_python_figure(controls, rounds))
    return figures

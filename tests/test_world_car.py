"""Vehicle physics: the figures the car model promises (assets/rc_car/README.md)."""

import mujoco
import numpy as np
import pytest

from rc_testbed import paths
from rc_testbed.world.commands import DriveTrainConfig, turning_radius_m
from rc_testbed.world.fleet import Fleet
from rc_testbed.world.scene import SceneConfig, build_model, set_car_pose
from rc_testbed.world.track import TrackConfig

STEPS_PER_CONTROL = 20  # 40 ms at the 2 ms physics step


@pytest.fixture(scope="module")
def proving_ground():
    """One car on a long straight (60 m), far from any bend."""
    config = SceneConfig(n_cars=1, track=TrackConfig(straight_x_m=60.0))
    model = build_model(config)
    return model, Fleet(model, config.track)


def drive(model, fleet, steering, throttle, seconds, x0=-28.0, y0=-8.5):
    data = mujoco.MjData(model)
    set_car_pose(model, data, 0, x0, y0, 0.0)
    mujoco.mj_forward(model, data)
    log = []
    for _ in range(int(round(seconds / (STEPS_PER_CONTROL * model.opt.timestep)))):
        fleet.apply(data, 0, steering, throttle)
        mujoco.mj_step(model, data, nstep=STEPS_PER_CONTROL)
        s = fleet.state(data, 0)
        log.append((data.time, s.x_m, s.y_m, s.yaw_rad, s.speed_mps, s.yaw_rate_rad_s))
    return np.array(log)


def test_full_throttle_reaches_24_kmh(proving_ground):
    log = drive(*proving_ground, 0.0, 1.0, 8.0)
    top_kmh = log[:, 4].max() * 3.6
    assert 24 * 0.9 <= top_kmh <= 24 * 1.1, top_kmh
    # It gets there like a 1/8 car: well under 4 s to 20 km/h.
    assert log[np.argmax(log[:, 4] * 3.6 > 20), 0] < 4.0


def test_zero_steering_drives_straight(proving_ground):
    log = drive(*proving_ground, 0.0, 0.8, 5.0)
    travelled = log[:, 1] - log[0, 1]
    row = np.argmax(travelled > 10.0)
    assert travelled[row] > 10.0
    assert abs(log[row, 2] - log[0, 2]) < 0.05


@pytest.mark.parametrize("steering", [1.0, -1.0, 0.5])
def test_low_speed_turning_radius_matches_ackermann(proving_ground, steering):
    model, fleet = proving_ground
    log = drive(model, fleet, steering, 0.12, 14.0, x0=0.0)
    # Steady state: speed / yaw rate is the radius of the chassis origin (mid-wheelbase).
    steady = log[len(log) // 2 :]
    radius = np.mean(np.abs(steady[:, 4] / steady[:, 5]))
    config = DriveTrainConfig()
    rear = turning_radius_m(steering, config)
    predicted = np.hypot(rear, config.wheelbase_m / 2)
    assert radius == pytest.approx(predicted, rel=0.10)
    assert np.sign(np.mean(steady[:, 5])) == np.sign(steering)  # positive steering turns left


def test_tyre_grip_limits_cornering(proving_ground):
    model, fleet = proving_ground
    log = drive(model, fleet, 1.0, 0.6, 8.0, x0=0.0)
    steady = log[len(log) // 2 :]
    # Acceleration of the chassis from its path (second differences at 25 Hz).
    dt = steady[1, 0] - steady[0, 0]
    accel = np.hypot(*(np.diff(steady[:, 1:3], n=2, axis=0) / dt**2).T)
    # Friction 1.0 caps it near 1 g, where the no-slip kinematics would ask for about 2 g.
    assert accel.mean() < 1.1 * 9.81
    kinematic = np.mean(steady[:, 4] ** 2) / np.hypot(turning_radius_m(1.0, DriveTrainConfig()), 0.165)
    assert kinematic > 1.5 * accel.mean()


def test_negative_throttle_brakes_then_reverses(proving_ground):
    model, fleet = proving_ground
    data = mujoco.MjData(model)
    set_car_pose(model, data, 0, -28.0, -8.5, 0.0, speed_mps=5.0)
    mujoco.mj_forward(model, data)
    speeds = []
    for _ in range(100):
        fleet.apply(data, 0, 0.0, -1.0)
        mujoco.mj_step(model, data, nstep=STEPS_PER_CONTROL)
        speeds.append(fleet.state(data, 0).speed_mps)
    speeds = np.array(speeds)
    stop = np.argmax(speeds < 0.05)
    assert 0 < stop < 50  # brakes from 5 m/s in under 2 s
    assert speeds[-1] < -2.0  # then reverses
    assert speeds[-1] > -0.6 * 6.9  # reverse is slower than forward


def test_standalone_car_scene_compiles_with_home_key():
    model = mujoco.MjModel.from_xml_path(str(paths.asset("rc_car/scene.xml")))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_step(model, data, nstep=500)
    assert abs(data.qpos[2] - 0.055) < 0.01  # rests on its tyres

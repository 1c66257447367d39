"""Scenes: compile, step under random commands, stay stable and deterministic."""

import mujoco
import numpy as np
import pytest

from rc_testbed.world import names
from rc_testbed.world.commands import CommandError
from rc_testbed.world.fleet import Fleet
from rc_testbed.world.scene import CAR_COLORS, SceneConfig, build_model, car_handles
from rc_testbed.world.track import TrackConfig

SCENES = {
    "one_car": SceneConfig(n_cars=1),
    "two_cars": SceneConfig(n_cars=2),
    "four_cars_small_track": SceneConfig(
        n_cars=4, track=TrackConfig(straight_x_m=8, straight_y_m=3, corner_radius_m=2)
    ),
}


def random_drive(config, seed, seconds=10.0):
    model = build_model(config)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(names.HOME_KEY).id)
    fleet = Fleet(model, config.track)
    rng = np.random.default_rng(seed)
    heights = []
    for _ in range(int(seconds / 0.04)):
        for car in range(fleet.n_cars):
            fleet.apply(data, car, *rng.uniform(-1, 1, size=2))
        mujoco.mj_step(model, data, nstep=20)
        heights.append([data.qpos[h.qpos_adr + 2] for h in fleet.handles])
    return model, data, np.array(heights)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SCENES))
def test_scene_steps_ten_seconds_of_random_commands_without_warnings(name):
    model, data, heights = random_drive(SCENES[name], seed=1)
    assert all(w.number == 0 for w in data.warning), [(i, w.number) for i, w in enumerate(data.warning) if w.number]
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    # Nothing flies off or sinks through the floor.
    assert heights.min() > 0.02 and heights.max() < 0.3


def test_same_seed_same_trajectory_different_seed_different():
    a = random_drive(SCENES["two_cars"], seed=3, seconds=2.0)[1].qpos.copy()
    b = random_drive(SCENES["two_cars"], seed=3, seconds=2.0)[1].qpos.copy()
    c = random_drive(SCENES["two_cars"], seed=4, seconds=2.0)[1].qpos.copy()
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3


def test_cars_are_one_model_attached_with_prefixes_and_distinct_paint():
    model = build_model(SceneConfig(n_cars=3))
    for i in range(3):
        h = car_handles(model, i)
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, h.fisheye_camera) >= 0
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, h.chase_camera) >= 0
        paint = model.material(names.car_name(i, names.CAR_PAINT_MATERIAL)).rgba
        np.testing.assert_allclose(paint, CAR_COLORS[i], atol=1e-6)
    # Identical physics: same masses and actuator parameters for every car.
    masses = [model.body_subtreemass[car_handles(model, i).body_id] for i in range(3)]
    assert masses[0] == pytest.approx(masses[1]) == pytest.approx(masses[2])
    assert 3.0 <= masses[0] <= 4.5


def test_bad_commands_name_the_car_and_field():
    config = SCENES["two_cars"]
    model = build_model(config)
    data = mujoco.MjData(model)
    fleet = Fleet(model, config.track)
    with pytest.raises(CommandError, match="car1: throttle"):
        fleet.apply(data, 1, 0.0, float("nan"))
    with pytest.raises(CommandError, match="car0: steering"):
        fleet.apply(data, 0, float("inf"), 0.0)
    assert fleet.apply(data, 0, 3.0, -7.0) == (1.0, -1.0)  # out of range clips


def test_car_to_car_contact_is_detected():
    config = SCENES["two_cars"]
    model = build_model(config)
    data = mujoco.MjData(model)
    fleet = Fleet(model, config.track)
    from rc_testbed.world.scene import set_car_pose

    set_car_pose(model, data, 0, 0.0, -6.5, 0.0, speed_mps=2.0)
    set_car_pose(model, data, 1, 0.6, -6.5, 0.0)
    seen = False
    for _ in range(40):
        fleet.apply(data, 0, 0.0, 0.5)
        mujoco.mj_step(model, data, nstep=20)
        seen |= (0, 1) in fleet.contacts(data)
    assert seen

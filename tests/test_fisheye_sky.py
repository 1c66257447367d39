"""The table sky: painted once per image where no face drew, against MuJoCo's own skybox pass."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import rc_testbed  # noqa: F401  (selects EGL before MuJoCo's GL module loads)
from rc_testbed.fisheye import FisheyeLens, FisheyeRenderer, cube, sky


def _sky_colour(z: np.ndarray) -> np.ndarray:
    """A made-up elevation sky: three different smooth channels of world z."""
    z = np.asarray(z, float)
    return np.stack([40 + 90 * (z + 1) / 2, 120 + 60 * z**2, 200 - 50 * np.sin(z)], axis=-1)


def test_fit_recovers_a_function_of_z_and_fills_empty_bins():
    rng = np.random.default_rng(0)
    z = rng.uniform(-1, 1, 200_000)
    z = z[(z < 0.2) | (z > 0.3)]  # a gap: those bins must be interpolated, not left black
    colours = _sky_colour(z) + rng.uniform(-0.5, 0.5, (z.size, 3))
    table, counts = sky.fit_sky_table(z, colours)
    assert (counts[int(1.2 / 2 * sky.N_BINS) + 1 : int(1.3 / 2 * sky.N_BINS)] == 0).all()
    lut = sky.lookup_table(table)
    probe = np.linspace(-1, 1, 4001, dtype=np.float32).reshape(1, -1)
    painted = sky.sky_image(lut, probe)[0].astype(float)
    np.testing.assert_array_less(np.abs(painted - _sky_colour(probe[0])), 1.5)


def test_tables_from_different_azimuths_disagree_for_an_azimuth_dependent_sky():
    rng = np.random.default_rng(1)
    z = rng.uniform(-1, 1, 50_000)
    same = [sky.fit_sky_table(z, _sky_colour(z)), sky.fit_sky_table(z[::-1], _sky_colour(z[::-1]))]
    assert sky.tables_agree(same) < 0.01
    other = sky.fit_sky_table(z, _sky_colour(z) + 5.0 * (z > 0)[:, None])  # what another azimuth might see
    assert sky.tables_agree([same[0], other]) > sky.AGREE_LEVELS


def test_z_index_rounds_and_tolerates_rounding_past_the_ends():
    z = np.array([[-1.001, -1.0, -0.5, 0.0, 0.6 / 127.5, 1.0, 1.001]], np.float32)
    assert sky.z_index(z).tolist() == [[0, 0, 64, 128, 128, 255, 255]]


def test_level_mount_looks_where_asked_with_up_towards_world_z():
    rot = sky.level_mount(0.5, 0.2)
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    looking = -rot[:, 2]
    np.testing.assert_allclose(looking, [np.cos(0.5) * np.cos(0.2), np.sin(0.5) * np.cos(0.2), np.sin(0.2)])
    assert rot[2, 0] == pytest.approx(0.0, abs=1e-12)  # no roll: camera x stays horizontal
    assert rot[2, 1] > 0


def test_atlas_rays_agree_with_the_lens_through_the_lookup_tables():
    lens = FisheyeLens()
    faces = cube.make_faces(lens, cube.default_face_px(lens))
    viewports, width, height = cube.layout(faces, 1)
    rays = cube.atlas_directions(viewports, width, height)
    map_x, map_y = cube.lookup_tables(lens, viewports, 1)
    inside = lens.inside_mask()
    # The atlas pixel each fisheye pixel samples nearest holds (almost) the fisheye pixel's ray.
    col = np.rint(map_x[inside]).astype(int)
    row = np.rint(map_y[inside]).astype(int)
    got = rays[row, col]
    want = lens.unproject(lens.pixel_centres()[inside])
    angle = np.arccos(np.clip(np.sum(got * want, axis=1), -1, 1))
    assert angle.max() < 1.0 / lens.f  # under one fisheye pixel
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-5)


# -- against MuJoCo's skybox (GL) -------------------------------------------------------


def _scene(sky_xml: str, more_geoms: str = "") -> mujoco.MjModel:
    """A floor, a grey box and a box that renders exactly black (and `more_geoms`), under `sky_xml`'s skybox."""
    return mujoco.MjModel.from_xml_string(f"""
    <mujoco>
      <visual><map znear="0.01"/></visual>
      <asset>
        {sky_xml}
        <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.2" rgb2="0.5 0.5 0.4" width="64" height="64"/>
        <material name="grid" texture="grid" texrepeat="6 6"/>
        <material name="black" rgba="0 0 0 1" specular="0" shininess="0" emission="0"/>
      </asset>
      <worldbody>
        <light pos="0 0 5" dir="0 0 -1" castshadow="false"/>
        <geom type="plane" size="6 6 0.1" material="grid"/>
        <geom type="box" size="0.3 0.3 0.3" pos="2 0.4 0.3" rgba="0.7 0.7 0.7 1"/>
        <geom name="black" type="box" size="0.2 0.2 0.6" pos="1.5 -0.6 0.8" material="black"/>
        <camera name="eye" pos="0 0 0.4"/>
        <camera name="eye2" pos="0 0 0.4"/>
        {more_geoms}
      </worldbody>
    </mujoco>""")


GRADIENT = (
    '<texture type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.15 0.15 0.18" width="128" height="128"/>'
)


def _roll(rot: np.ndarray, roll_rad: float) -> np.ndarray:
    """`rot` turned about its own optical axis."""
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    return rot @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _point(model: mujoco.MjModel, data: mujoco.MjData, camera: str, rot: np.ndarray) -> None:
    """Aim `camera` (after kinematics): the renderer reads data.cam_xmat."""
    data.cam_xmat[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)] = rot.reshape(-1)


def _poses(model: mujoco.MjModel):
    """Data with both cameras at a few orientations: level, pitched, rolled, turned."""
    for yaw, pitch, roll in ((0.0, 0.0, 0.0), (0.3, 0.35, 0.0), (-0.2, 0.0, 0.5), (2.5, -0.2, -0.3)):
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)  # the cameras at their 0.4 m, not in the floor's plane
        _point(model, data, "eye", _roll(sky.level_mount(yaw, pitch), roll))
        _point(model, data, "eye2", _roll(sky.level_mount(yaw + 1.0, pitch * 0.5), -roll))
        yield data


@pytest.mark.render
def test_table_sky_looks_like_mujocos_sky():
    model = _scene(GRADIENT)
    mounts = ["eye", "eye2"]
    with FisheyeRenderer(model, mounts) as table, FisheyeRenderer(model, mounts, sky="mujoco") as drawn:
        assert (table.sky_mode, drawn.sky_mode) == ("table", "mujoco")
        assert table.sky_calibration_error <= sky.AGREE_LEVELS
        for data in _poses(model):
            ours, theirs = table.render(data).astype(int), drawn.render(data).astype(int)
            diff = np.abs(ours - theirs)
            assert diff.max() <= 3 and diff.mean() < 0.3, (diff.max(), diff.mean())
            assert (theirs > 60).any(axis=-1).mean() > 0.2, "the sky should fill much of the image"


@pytest.mark.render
def test_black_geometry_in_front_of_the_sky_stays_black():
    # The sky goes where no face drew (alpha kept its clear value), not where the colour is black.
    model = _scene(GRADIENT)
    data = next(_poses(model))
    with FisheyeRenderer(model, ["eye"]) as table, FisheyeRenderer(model, ["eye"], sky="mujoco") as drawn:
        theirs = drawn.render(data)[0]
        ours = table.render(data)[0]
    black = (theirs == 0).all(axis=-1) & FisheyeLens().inside_mask()
    assert black.sum() > 50, "the black box should be in view"
    assert ours[black].max() == 0


@pytest.mark.render
def test_uniform_sky_has_no_seams():
    model = _scene(
        '<texture type="skybox" builtin="flat" rgb1="0.3 0.5 0.7" rgb2="0.3 0.5 0.7" width="32" height="32"/>'
    )
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    _point(model, data, "eye", sky.level_mount(0.4, 1.2))
    data.cam_xpos[0] = [0, 0, 50.0]  # high above the scene, looking up: nothing but sky
    lens = FisheyeLens()
    with FisheyeRenderer(model, ["eye"], lens=lens) as cam:
        assert cam.sky_mode == "table"
        image = cam.render(data)[0].astype(int)
    sky_pixels = image[lens.inside_mask()]
    ref = np.array([0.3, 0.5, 0.7]) * 255
    assert np.abs(sky_pixels - ref).max() <= 2


@pytest.mark.render
def test_sky_that_varies_with_azimuth_is_left_to_mujoco():
    model = _scene('<texture type="skybox" builtin="checker" rgb1="1 1 1" rgb2="0 0 0.5" width="64" height="64"/>')
    data = next(_poses(model))
    with FisheyeRenderer(model, ["eye"]) as auto, FisheyeRenderer(model, ["eye"], sky="mujoco") as drawn:
        assert auto.sky_mode == "mujoco"
        np.testing.assert_array_equal(auto.render(data), drawn.render(data))


@pytest.mark.render
def test_sky_modes_without_a_skybox_and_under_quality():
    plain = _scene("")
    with FisheyeRenderer(plain, ["eye"]) as cam:
        assert cam.sky_mode == "none"
    with FisheyeRenderer(_scene(GRADIENT), ["eye"], quality="quality") as cam:
        assert cam.sky_mode == "mujoco"  # MSAA blends edges with the empty background
    with pytest.raises(ValueError, match="sky must be one of"):
        FisheyeRenderer(plain, ["eye"], sky="painted")


@pytest.mark.render
def test_sky_shows_through_translucent_geoms():
    # mjr_render blends a translucent geom without writing depth or full alpha, so a sky painted
    # afterwards would cover it: such frames have MuJoCo draw the sky (painted, the pane's pixels
    # were off by up to 103 levels). Made opaque, the same pane leaves the sky to the table again.
    model = _scene(
        GRADIENT, '<geom name="pane" type="box" size="0.05 1.2 1.2" pos="1.2 0 1.3" rgba="0.2 0.9 0.2 0.4"/>'
    )
    data = next(_poses(model))
    with FisheyeRenderer(model, ["eye"]) as table, FisheyeRenderer(model, ["eye"], sky="mujoco") as drawn:
        assert table.sky_mode == "table"
        np.testing.assert_array_equal(table.render(data), drawn.render(data))
        model.geom("pane").rgba[3] = 1.0
        ours, theirs = table.render(data).astype(int), drawn.render(data).astype(int)
        assert 0 < np.abs(ours - theirs).max() <= 3, "opaque, the pane lets the table paint the sky"

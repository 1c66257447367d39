"""FisheyeRenderer against references that do not use the renderer: the lens formulas."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import rc_testbed  # noqa: F401  (selects EGL before MuJoCo's GL module loads)
from rc_testbed.fisheye import FisheyeLens, FisheyeRenderer
from rc_testbed.fisheye.demo_scene import MOUNTS, build_demo_scene

pytestmark = pytest.mark.render

# (theta_deg, phi_deg, rgb): direction from the mount as off-axis angle and image
# azimuth (phi = 0 towards +x right, 90 towards +y up), and a colour to find it by.
MARKERS = (
    (0.0, 0.0, (1, 0, 0)),
    (45.0, 30.0, (0, 1, 0)),
    (45.0, 225.0, (0, 0, 1)),  # through the corner where front, left and down faces meet
    (80.0, 180.0, (1, 1, 0)),
    (80.0, 90.0, (1, 0, 1)),
    (91.0, 0.0, (0, 1, 1)),  # just behind the image plane, on the right face
    (91.5, 270.0, (1, 1, 1)),  # just behind the image plane, on the down face
)
MARKER_DIST_M = 1.0


def _direction(theta_deg: float, phi_deg: float) -> np.ndarray:
    t, p = math.radians(theta_deg), math.radians(phi_deg)
    return np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), -math.cos(t)])


def _marker_scene(theta_offset_deg: float = 0.0) -> mujoco.MjModel:
    """Emissive spheres at MARKERS directions from a camera at the origin, black elsewhere.

    The camera is rotated about world z by theta_offset_deg (markers stay put).
    World frame = camera frame when unrotated: the camera looks along world -z.
    """
    spheres = []
    for i, (theta, phi, rgb) in enumerate(MARKERS):
        pos = _direction(theta, phi) * MARKER_DIST_M
        # Smaller spheres near the image circle so the edge does not clip the blob.
        radius = 0.03 if theta < 85 else 0.02
        r, g, b = rgb
        spheres.append(
            f'<geom name="m{i}" type="sphere" size="{radius}" pos="{pos[0]} {pos[1]} {pos[2]}" '
            f'rgba="{r} {g} {b} 1" material="glow" contype="0" conaffinity="0"/>'
        )
    euler = f"0 0 {theta_offset_deg}"
    xml = f"""
    <mujoco>
      <compiler angle="degree"/>
      <statistic extent="2" center="0 0 0"/>
      <visual>
        <headlight ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
        <map znear="0.01"/>
      </visual>
      <asset><material name="glow" emission="1" specular="0" shininess="0"/></asset>
      <worldbody>
        <camera name="eye" pos="0 0 0" euler="{euler}"/>
        <camera name="eye2" pos="0 0 0" euler="0 90 0"/>
        {"".join(spheres)}
      </worldbody>
    </mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def _render(model, mounts, **kw) -> np.ndarray:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with FisheyeRenderer(model, mounts, **kw) as cam:
        return cam.render(data)


def _centroid(image: np.ndarray, rgb) -> np.ndarray:
    """Intensity-weighted centroid (u, v) in continuous pixel coordinates of one marker colour."""
    img = image.astype(np.float64) / 255.0
    want = np.asarray(rgb, dtype=bool)
    on = img[..., want].min(axis=-1)
    off = img[..., ~want].max(axis=-1) if (~want).any() else np.zeros(on.shape)
    weight = np.clip(on - off, 0.0, None)
    weight[weight < 0.2] = 0.0
    assert weight.sum() > 0.5, f"marker {rgb} not visible"
    rows, cols = np.nonzero(weight)
    w = weight[rows, cols]
    return np.array([np.sum((cols + 0.5) * w) / w.sum(), np.sum((rows + 0.5) * w) / w.sum()])


@pytest.mark.parametrize("model_name", ["equidistant", "equisolid"])
def test_markers_land_where_project_says(model_name):
    lens = FisheyeLens(size=160, fov_deg=185.0, model=model_name)
    image = _render(_marker_scene(), ["eye"], lens=lens)[0]
    for theta, phi, rgb in MARKERS:
        expected = lens.project(_direction(theta, phi)[None])[0]
        found = _centroid(image, rgb)
        err = np.hypot(*(found - expected))
        assert err <= 1.5, f"marker at theta={theta} phi={phi}: found {found}, lens says {expected} ({err:.2f} px)"


def test_uniform_surroundings_render_without_seams():
    # Six emissive walls of one colour around the camera: every ray sees the same colour,
    # so any face-border artefact (gaps, double sampling, black lines) shows up.
    walls = "".join(
        f'<geom type="box" size="{sx} {sy} {sz}" pos="{px} {py} {pz}" material="glow" rgba="0.6 0.4 0.2 1"/>'
        for sx, sy, sz, px, py, pz in [
            (0.1, 3, 3, 2, 0, 0),
            (0.1, 3, 3, -2, 0, 0),
            (3, 0.1, 3, 0, 2, 0),
            (3, 0.1, 3, 0, -2, 0),
            (3, 3, 0.1, 0, 0, 2),
            (3, 3, 0.1, 0, 0, -2),
        ]
    )
    model = mujoco.MjModel.from_xml_string(f"""
    <mujoco>
      <visual><headlight ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/><map znear="0.01"/></visual>
      <asset><material name="glow" emission="1" specular="0" shininess="0"/></asset>
      <worldbody><camera name="eye" pos="0.3 -0.2 0.1" euler="0.3 0.7 0.2"/>{walls}</worldbody>
    </mujoco>""")
    lens = FisheyeLens()
    image = _render(model, ["eye"], lens=lens)[0].astype(int)
    inside = lens.inside_mask()
    ref = image[lens.size // 2, lens.size // 2]
    assert ref.min() > 20, "the walls should be visible"
    assert np.abs(image[inside] - ref).max() <= 2, "seam or gap inside the image circle"
    assert image[~inside].max() == 0, "pixels outside the image circle must be black"


def test_output_shape_dtype_and_black_outside_circle():
    model = build_demo_scene()
    lens = FisheyeLens(size=96)
    images = _render(model, list(MOUNTS), lens=lens)
    assert images.shape == (2, 96, 96, 3) and images.dtype == np.uint8
    assert images[:, ~lens.inside_mask()].max() == 0
    assert images[:, lens.inside_mask()].mean() > 20


def test_mounts_render_independently():
    model = _marker_scene()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with FisheyeRenderer(model, ["eye", "eye2", "eye"]) as cam:
        a, b, c = cam.render(data)
    assert np.array_equal(a, c), "the same mount rendered twice in one frame must match"
    assert np.abs(a.astype(int) - b.astype(int)).sum() > 1000, "a rotated mount must see something else"
    # Rotating the mount turns the image: the on-axis marker stays, the others move.
    rotated = _render(_marker_scene(theta_offset_deg=40.0), ["eye"])[0]
    assert np.hypot(*(_centroid(rotated, MARKERS[0][2]) - _centroid(a, MARKERS[0][2]))) < 0.5
    assert np.hypot(*(_centroid(rotated, MARKERS[1][2]) - _centroid(a, MARKERS[1][2]))) > 10


def test_small_offscreen_buffer_is_grown():
    lens = FisheyeLens(size=64)
    small = _render(build_demo_scene(offwidth_px=32, offheight_px=32), list(MOUNTS), lens=lens)
    normal = _render(build_demo_scene(), list(MOUNTS), lens=lens)
    assert np.array_equal(small, normal)


def test_unknown_mount_names_the_models_cameras():
    with pytest.raises(ValueError, match="car0/fisheye"):
        FisheyeRenderer(build_demo_scene(), ["car7/fisheye"])


def test_render_after_close_raises():
    model = build_demo_scene()
    data = mujoco.MjData(model)
    cam = FisheyeRenderer(model, [MOUNTS[0]], lens=FisheyeLens(size=32))
    cam.render(data)
    cam.close()
    cam.close()  # idempotent
    with pytest.raises(RuntimeError, match="close"):
        cam.render(data)


def test_model_is_not_modified():
    model = build_demo_scene()
    before = (model.vis.quality.offsamples, model.vis.quality.shadowsize, model.light_castshadow.copy())
    _render(model, [MOUNTS[0]], lens=FisheyeLens(size=32), quality="fast")
    after = (model.vis.quality.offsamples, model.vis.quality.shadowsize, model.light_castshadow.copy())
    assert before[:2] == after[:2] and np.array_equal(before[2], after[2])


def _track_frame():
    from rc_testbed.world.scene import build_model

    model = build_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    return model, data


def test_stacking_faces_in_the_atlas_changes_the_image_by_at_most_two_levels(monkeypatch):
    # The trimmed up and down faces share one atlas column (cube.layout). A face drawn at
    # another place in the buffer rasterises a hair differently (llvmpipe's viewport
    # transform rounds otherwise), so a few pixels may move by a level or two, never more,
    # against every face side by side, on the track scene with both mounts.
    from rc_testbed.fisheye import cube

    model, data = _track_frame()
    mounts = ["car0/fisheye", "car1/fisheye"]
    with FisheyeRenderer(model, mounts) as cam:
        stacked = cam.render(data).astype(int)
        assert cam.atlas_shape == (2 * 112, 316)  # 418 x 102 a mount side by side

    def side_by_side(faces, n_mounts):
        row_h, viewports = max(f.height_px for f in faces), []
        for m in range(n_mounts):
            x = 0
            for f in faces:
                viewports.append(cube.Viewport(m, f, x, m * row_h))
                x += f.width_px
        return viewports, sum(f.width_px for f in faces), n_mounts * row_h

    monkeypatch.setattr(cube, "layout", side_by_side)
    with FisheyeRenderer(model, mounts) as cam:
        before = cam.render(data).astype(int)
    difference = np.abs(stacked - before).max(axis=-1)
    assert difference.max() <= 2
    assert (difference > 0).mean() < 0.005


def _without_face_buffers(cam: FisheyeRenderer) -> FisheyeRenderer:
    """`cam` drawing every face into its viewport of the one atlas buffer, as with shadows."""
    assert cam._face_buffers is not None
    cam._face_buffers.free()
    cam._face_buffers = None
    return cam


def test_faces_drawn_in_their_own_buffers_change_the_image_by_at_most_two_levels():
    # Each face has its own framebuffer so that mjr_render's clear covers all of it (fast on
    # llvmpipe) and is read into its place in the atlas. Drawn at another place, a face
    # rasterises a hair differently: a few pixels may move by a level or two, never more,
    # against every face drawn in the one atlas buffer (track scene, both mounts).
    model, data = _track_frame()
    mounts = ["car0/fisheye", "car1/fisheye"]
    with FisheyeRenderer(model, mounts) as own, _without_face_buffers(FisheyeRenderer(model, mounts)) as shared:
        ours, theirs = own.render(data).astype(int), shared.render(data).astype(int)
    difference = np.abs(ours - theirs).max(axis=-1)
    assert difference.max() <= 2
    assert (difference > 0).mean() < 0.005


def test_shadows_keep_every_face_in_the_atlas():
    # MuJoCo's shadow pass binds its own buffer in the middle of mjr_render, so faces drawn with
    # shadows cannot go to their own buffers: the renderer draws them in the atlas instead.
    from rc_testbed.gl import RenderQuality

    shadows_no_msaa = RenderQuality("shadows", shadows=True, reflections=False, offsamples=0, shadowsize_px=1024)
    model = build_demo_scene()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lens = FisheyeLens(size=64)
    with (
        FisheyeRenderer(model, ["car1/fisheye"], lens=lens, quality=shadows_no_msaa) as cam,
        _without_face_buffers(FisheyeRenderer(model, ["car1/fisheye"], lens=lens, quality=shadows_no_msaa)) as atlas,
        FisheyeRenderer(model, ["car1/fisheye"], lens=lens) as no_shadows,
    ):
        shadowed = cam.render(data)
        np.testing.assert_array_equal(shadowed, atlas.render(data))
        assert np.abs(shadowed.astype(int) - no_shadows.render(data)).max() > 30, "the shadows should show"


def test_eye_views_write_the_cameras_the_bindings_read():
    from rc_testbed.fisheye import eye_table

    model = build_demo_scene()
    scene = mujoco.MjvScene(model, maxgeom=100)
    views = eye_table.eye_table(scene)
    assert views is not None
    floats, ints = views
    floats[:, eye_table.POSE_AND_FRUSTUM] = np.arange(13, dtype=np.float32)
    floats[:, eye_table.NEAR], floats[:, eye_table.FAR], ints[:, eye_table.ORTHOGRAPHIC] = 0.25, 40.0, 1
    for eye in scene.camera:
        np.testing.assert_array_equal(np.concatenate([eye.pos, eye.forward, eye.up]), np.arange(9))
        assert (eye.frustum_center, eye.frustum_width, eye.frustum_bottom, eye.frustum_top) == (9, 10, 11, 12)
        assert (eye.frustum_near, eye.frustum_far, eye.orthographic) == (0.25, 40.0, 1)
    # The renderer without the views (as if the struct had changed) draws the same images.
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with FisheyeRenderer(model, list(MOUNTS)) as viewed, FisheyeRenderer(model, list(MOUNTS)) as bound:
        bound._eye_views = None
        np.testing.assert_array_equal(viewed.render(data), bound.render(data))


def test_face_buffers_keep_mujocos_depth_format():
    # MuJoCo draws with a reversed depth range into 32-bit float depth where the GL has it; a face
    # buffer with coarser depth could resolve near-coincident surfaces differently.
    from OpenGL import GL

    def depth_format(renderbuffer: int) -> int:
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, renderbuffer)
        return int(GL.glGetRenderbufferParameteriv(GL.GL_RENDERBUFFER, GL.GL_RENDERBUFFER_INTERNAL_FORMAT))

    model = build_demo_scene()
    with FisheyeRenderer(model, [MOUNTS[0]], lens=FisheyeLens(size=32)) as cam:
        cam._check_open()
        assert cam._face_buffers is not None
        theirs = depth_format(int(cam._mjr_context.offDepthStencil))
        ours = {depth_format(rb) for rb in cam._face_buffers._renderbuffers[1::2]}  # colour, depth per face
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, 0)
    assert ours == {theirs}

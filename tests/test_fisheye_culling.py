"""Per-face culling: conservative against brute force, and the rendered image never changes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import rc_testbed  # noqa: F401  (selects EGL before MuJoCo's GL module loads)
from rc_testbed.fisheye import FisheyeLens, FisheyeRenderer, cube, culling
from rc_testbed.fisheye.geom_table import geom_table

NEAR, FAR = 0.05, 20.0


def _faces():
    faces = cube.make_faces(FisheyeLens(), cube.default_face_px(FisheyeLens()))
    forward = np.array([f.forward for f in faces], float)
    up = np.array([f.up for f in faces], float)
    extents = np.array([[f.a0, f.a1, f.b0, f.b1] for f in faces], float)
    return faces, forward, up, extents


def _inside(points: np.ndarray, forward, up, extents) -> np.ndarray:
    """(F, P) reference: is each point strictly inside each face's frustum (tan-angle test)?"""
    right = np.cross(forward, up)
    z, x, y = forward @ points.T, right @ points.T, up @ points.T
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = x / z, y / z
    return (
        (z > NEAR)
        & (z < FAR)
        & (a > extents[:, :1])
        & (a < extents[:, 1:2])
        & (b > extents[:, 2:3])
        & (b < extents[:, 3:4])
    )


def _sphere_bounds(radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds that leave the sphere to decide: identity axes, half sizes = radius."""
    return np.broadcast_to(np.eye(3), (len(radii), 3, 3)), np.repeat(np.asarray(radii, float)[:, None], 3, axis=1)


def _random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    return q


def _random_boxes(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """(centres, half sizes, axes, bounding radii) of `n` flat and long boxes at random orientations."""
    centres = rng.uniform(-2, 2, (n, 3))
    half_sizes = rng.uniform(0.005, 0.4, (n, 3)) * rng.uniform(0.1, 1.0, (n, 1)) ** np.array([0.0, 1.0, 2.0])
    axes = _random_rotations(rng, n)
    return centres, half_sizes, axes, np.linalg.norm(half_sizes, axis=1)


def test_spheres_are_only_culled_when_wholly_outside():
    _, forward, up, extents = _faces()
    normals, offsets = culling.frustum_planes(forward, up, extents, NEAR, FAR)
    rng = np.random.default_rng(0)
    centres = rng.uniform(-3, 3, (400, 3))
    radii = rng.uniform(0.01, 1.0, 400)
    visible = culling.bounds_visible(normals, offsets, centres, radii, *_sphere_bounds(radii))
    # Sample each sphere's volume: a culled sphere may have no sample inside the face.
    samples = rng.normal(size=(400, 300, 3))
    samples *= (rng.uniform(0, 1, (400, 300, 1)) ** (1 / 3)) / np.linalg.norm(samples, axis=2, keepdims=True)
    points = centres[:, None, :] + radii[:, None, None] * samples
    inside = _inside(points.reshape(-1, 3), forward, up, extents).reshape(len(forward), 400, 300).any(axis=2)
    assert not (inside & ~visible).any(), "a sphere with points inside a face was culled"
    # And the test is useful: most spheres wholly outside a face are culled from it.
    assert (~visible).sum() > 0.5 * (~inside).sum()


def test_boxes_are_only_culled_when_wholly_outside_and_cull_more_than_their_spheres():
    # Flat and long boxes at random orientations (a car's shell, a wing), with their bounding spheres.
    _, forward, up, extents = _faces()
    normals, offsets = culling.frustum_planes(forward, up, extents, NEAR, FAR)
    rng = np.random.default_rng(3)
    n = 400
    centres, half_sizes, axes, radii = _random_boxes(rng, n)
    visible = culling.bounds_visible(normals, offsets, centres, radii, axes, half_sizes)
    # Points through each box's volume and on its corners.
    local = rng.uniform(-1, 1, (n, 400, 3))
    local[:, :8] = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    points = centres[:, None, :] + np.einsum("gij,gpj->gpi", axes, local * half_sizes[:, None, :])
    inside = _inside(points.reshape(-1, 3), forward, up, extents).reshape(len(forward), n, 400).any(axis=2)
    assert not (inside & ~visible).any(), "a box with points inside a face was culled"
    spheres_only = culling.bounds_visible(normals, offsets, centres, radii, *_sphere_bounds(radii))
    assert not (visible & ~spheres_only).any(), "the box bound may only ever cull more than the sphere"
    assert (spheres_only & ~visible).sum() > 0.05 * spheres_only.sum(), "the boxes culled nothing the spheres kept"


def test_planes_taken_to_the_world_cull_as_geoms_taken_to_the_mount():
    # The renderer moves a mount's 30 frustum planes into the world instead of every geom into
    # the mount's frame: the same answer for any mount pose.
    normals, offsets = culling.frustum_planes(*_faces()[1:], NEAR, FAR)
    centres, half_sizes, axes, radii = _random_boxes(np.random.default_rng(4), 500)
    rng = np.random.default_rng(5)
    culled = 0
    for rot, pos in zip(_random_rotations(rng, 5), rng.uniform(-1, 1, (5, 3))):
        in_mount = culling.bounds_visible(normals, offsets, (centres - pos) @ rot, radii, rot.T @ axes, half_sizes)
        world_normals = normals @ rot.T
        in_world = culling.bounds_visible(
            world_normals, offsets - world_normals @ pos, centres, radii, axes, half_sizes
        )
        np.testing.assert_array_equal(in_world, in_mount)
        culled += int((~in_world).sum())
    assert culled > 0


def test_sphere_cases_by_hand():
    faces, forward, up, extents = _faces()
    normals, offsets = culling.frustum_planes(forward, up, extents, NEAR, FAR)
    front = [f.name for f in faces].index("front")
    up_face = [f.name for f in faces].index("up")
    on_axis = np.array([[0.0, 0.0, -2.0]])
    behind = np.array([[0.0, 0.0, 2.0]])

    def visible(centre, radius):
        radii = np.array([radius])
        return culling.bounds_visible(normals, offsets, centre, radii, *_sphere_bounds(radii))

    assert visible(on_axis, 0.1)[front, 0]
    assert not visible(on_axis, 0.1)[up_face, 0]
    assert not visible(behind, 0.1).any()
    # Straddling the camera: a big sphere around the eye is in every face.
    assert visible(behind, 2.5).all()


def _cluttered_scene() -> mujoco.MjModel:
    """Geoms in every direction around a camera, many straddling the cube-face borders."""
    rng = np.random.default_rng(1)
    geoms = []
    for i in range(60):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        pos = d * rng.uniform(0.3, 3.0)
        kind = ("sphere", "box", "capsule", "cylinder", "ellipsoid")[i % 5]
        rgb = rng.uniform(0.2, 1.0, 3)
        geoms.append(
            f'<geom type="{kind}" size="0.08 0.05 0.12" pos="{pos[0]:.4f} {pos[1]:.4f} {pos[2]:.4f}" '
            f'euler="{rng.uniform(0, 180):.1f} {rng.uniform(0, 180):.1f} 0" rgba="{rgb[0]:.3f} {rgb[1]:.3f} {rgb[2]:.3f} 1"/>'
        )
    xml = f"""
    <mujoco>
      <statistic extent="4" center="0 0 0"/>
      <worldbody>
        <light pos="0 0 5" dir="0 0 -1"/>
        <geom type="plane" size="5 5 0.5" pos="0 0 -0.6" rgba="0.4 0.5 0.4 1"/>
        <body name="rig">
          <freejoint/>
          <camera name="eye" pos="0 0 0"/>
          <geom type="box" size="0.1 0.1 0.05" pos="0 -0.2 0" rgba="0.8 0.2 0.2 1"/>
        </body>
        {"".join(geoms)}
      </worldbody>
    </mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


@pytest.mark.render
def test_culling_never_changes_the_image():
    model = _cluttered_scene()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    with (
        FisheyeRenderer(model, ["eye"], cull=True) as culled,
        FisheyeRenderer(model, ["eye"], cull=False) as full,
    ):
        hidden_total = 0
        for _ in range(6):
            quat = rng.normal(size=4)
            data.qpos[3:7] = quat / np.linalg.norm(quat)
            mujoco.mj_forward(model, data)
            a, b = culled.render(data), full.render(data)
            np.testing.assert_array_equal(a, b)
            _, _, face_types = culled._face_geom_types(
                data.cam_xmat[culled._cam_ids].reshape(-1, 3, 3), data.cam_xpos[culled._cam_ids], 0.04, 200.0
            )
            hidden_total += int((face_types == mujoco.mjtGeom.mjGEOM_NONE).sum())
        assert hidden_total > 0, "nothing was culled: the test would not notice culling bugs"


@pytest.mark.render
def test_culling_follows_the_scene_when_its_geom_list_changes():
    # The culled-geom layout is kept between frames; hiding and showing geoms changes the
    # scene's list (indices shift), which must not leave a stale layout behind.
    model = _cluttered_scene()
    model.geom_group[2::3] = 3  # a third of the clutter in group 3
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with (
        FisheyeRenderer(model, ["eye"], cull=True) as culled,
        FisheyeRenderer(model, ["eye"], cull=False) as full,
    ):
        counts = []
        for shown in (1, 0, 1):
            for cam in (culled, full):
                cam._option.geomgroup[3] = shown
            np.testing.assert_array_equal(culled.render(data), full.render(data))
            counts.append(culled._scene.ngeom)
        assert counts[1] < counts[0] == counts[2], counts


def _world() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The project's two-car track scene at its home keyframe."""
    from rc_testbed.world import scene as world_scene

    model = world_scene.build_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.render
def test_world_scene_renders_the_same_with_and_without_culling():
    model, data = _world()
    mounts = ["car0/fisheye", "car1/fisheye"]
    with FisheyeRenderer(model, mounts, cull=True) as culled, FisheyeRenderer(model, mounts, cull=False) as full:
        np.testing.assert_array_equal(culled.render(data), full.render(data))


@pytest.mark.render
def test_a_randomised_overtake_renders_the_same_with_and_without_culling():
    # Both cars driving, close, with randomised cameras, light and materials: every frame.
    from rc_testbed import suite
    from rc_testbed.gl import apply_render_quality

    env = suite.load("track", "overtake_straight", task_kwargs={"randomization": True, "random": 2, "agents": 2})
    env.reset()
    physics = env.physics
    apply_render_quality(physics.model.ptr, "fast")
    mounts = ["car0/fisheye", "car1/fisheye"]
    rng = np.random.default_rng(0)
    with (
        FisheyeRenderer(physics.model.ptr, mounts, cull=True) as culled,
        FisheyeRenderer(physics.model.ptr, mounts, cull=False) as full,
    ):
        for _ in range(25):
            np.testing.assert_array_equal(culled.render(physics.data.ptr), full.render(physics.data.ptr))
            if env.step([np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.4, 0.9)]) for _ in mounts]).last():
                break
    env.close()


@pytest.mark.render
def test_culled_geoms_out_of_order_in_the_scene_render_the_same():
    # An infinite plane between the geoms (never culled): the culled rows skip it, and the faces'
    # types must still land on the right geoms.
    geoms = """
        <geom type="box" size="0.2 0.2 0.2" pos="0 0 -1" rgba="1 0 0 1"/>
        <geom type="plane" size="0 0 0.1" pos="0 -0.8 0" zaxis="0 1 0" rgba="0.3 0.5 0.3 1"/>
        <geom type="sphere" size="0.2" pos="0 0 1.5" rgba="0 0 1 1"/>
        <geom type="capsule" size="0.1 0.3" pos="1.2 0 -0.4" rgba="0 1 0 1"/>
        <geom type="ellipsoid" size="0.1 0.2 0.3" pos="-1.1 0.4 0.2" rgba="1 1 0 1"/>"""
    hidden = 0
    for rows, face_types in _turned_rig(geoms, np.random.default_rng(5).normal(size=(4, 4))):
        assert rows.tolist() == [0, 2, 3, 4], rows
        hidden += int((face_types == mujoco.mjtGeom.mjGEOM_NONE).sum())
    assert hidden > 0


def _turned_rig(geoms: str, quats, rig_pos: str = "0 0 0"):
    """(culled rows, face types) with a free camera rig at `rig_pos` among `geoms` (MJCF), turned to
    each of `quats`, after asserting that the culled and unculled renderers draw the same images."""
    model = mujoco.MjModel.from_xml_string(f"""
    <mujoco>
      <worldbody>
        <light pos="0 0 3"/>
        <body name="rig" pos="{rig_pos}"><freejoint/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
          <camera name="eye"/></body>
        {geoms}
      </worldbody>
    </mujoco>""")
    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    with FisheyeRenderer(model, ["eye"], cull=True) as culled, FisheyeRenderer(model, ["eye"], cull=False) as full:
        for quat in quats:
            data.qpos[3:7] = quat / np.linalg.norm(quat)
            mujoco.mj_forward(model, data)
            np.testing.assert_array_equal(culled.render(data), full.render(data))
            rows, _, face_types = culled._face_geom_types(
                data.cam_xmat[:1].reshape(-1, 3, 3), data.cam_xpos[:1], *culled._near_far()
            )
            yield rows, face_types


@pytest.mark.render
def test_culling_switches_off_with_shadows_and_leaves_the_scene_as_built():
    model = _cluttered_scene()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with FisheyeRenderer(model, ["eye"], quality="quality") as cam:
        assert cam._face_geom_types(data.cam_xmat[:1].reshape(-1, 3, 3), data.cam_xpos[:1], 0.04, 200.0) is None
    with FisheyeRenderer(model, ["eye"]) as cam:
        cam.render(data)
        types_after = [g.type for g in cam._scene.geoms[: cam._scene.ngeom]]
        reference = mujoco.MjvScene(model, maxgeom=1000)
        mujoco.mjv_updateScene(
            model, data, mujoco.MjvOption(), None, cam._camera, mujoco.mjtCatBit.mjCAT_ALL, reference
        )
        assert types_after == [g.type for g in reference.geoms[: reference.ngeom]]


def test_geom_table_aliases_the_scene_geoms():
    model = _cluttered_scene()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    scene = mujoco.MjvScene(model, maxgeom=200)
    mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, mujoco.MjvCamera(), mujoco.mjtCatBit.mjCAT_ALL, scene)
    table = geom_table(scene)
    assert table is not None, "mjvGeom layout differs from mjvisualize.h: the fast path is off"
    for i, g in enumerate(scene.geoms[: scene.ngeom]):
        row = table[i]
        assert (row["type"], row["objtype"], row["objid"]) == (g.type, g.objtype, g.objid)
        np.testing.assert_array_equal(row["pos"], g.pos)
        np.testing.assert_array_equal(row["mat"], g.mat.reshape(-1))
        assert row["modelrbound"] == np.float32(g.modelrbound)
    table["type"][0] = mujoco.mjtGeom.mjGEOM_NONE
    assert scene.geoms[0].type == mujoco.mjtGeom.mjGEOM_NONE


@pytest.mark.render
def test_sky_sampled_without_mipmaps_looks_the_same():
    from OpenGL import GL

    from rc_testbed import gl

    model, data = _world()
    with FisheyeRenderer(model, ["car0/fisheye"]) as cam:
        bilinear = cam.render(data).copy()
        con = cam._mjr_context
        sky = [i for i in range(con.ntexture) if con.textureType[i] == mujoco.mjtTexture.mjTEXTURE_SKYBOX]
        assert sky, "the world scene has a skybox"
        cam._gl_context.make_current()
        GL.glBindTexture(GL.GL_TEXTURE_CUBE_MAP, int(con.texture[sky[0]]))
        GL.glTexParameteri(GL.GL_TEXTURE_CUBE_MAP, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR_MIPMAP_LINEAR)
        trilinear = cam.render(data)
        assert np.abs(bilinear.astype(int) - trilinear).max() <= 1
        assert gl.skip_sky_mipmaps(con, model, cam.face_px), "128 texels over 90 deg: bilinear applies"
        # A sky with many texels per pixel keeps its mipmaps (it would alias).
        assert not gl.skip_sky_mipmaps(con, model, px_per_90deg=model.tex_width[sky[0]] / 2.0)


@pytest.mark.render
def test_a_capsule_whose_end_cap_alone_reaches_into_view_is_drawn():
    # A capsule along the optical axis beyond the far plane but for the tip of its near end
    # cap: its box bound must hold the caps (size is radius and half length of the
    # cylinder part alone), or the tip the camera sees would be culled.
    radius, half_length, far = 0.4, 1.0, 4.0  # far = zfar x extent
    centre = far + half_length + 0.5 * radius  # the cylinder part ends 0.5 r past the far plane
    xml = f"""
    <mujoco>
      <statistic extent="2" center="0 0 0"/>
      <visual><map znear="0.01" zfar="{far / 2}"/><headlight ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/></visual>
      <asset><material name="glow" emission="1"/></asset>
      <worldbody>
        <camera name="eye" pos="0 0 0"/>
        <geom type="capsule" size="{radius} {half_length}" pos="0 0 {-centre}" rgba="1 1 1 1" material="glow"/>
      </worldbody>
    </mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with FisheyeRenderer(model, ["eye"], cull=True) as culled, FisheyeRenderer(model, ["eye"], cull=False) as full:
        a, b = culled.render(data)[0], full.render(data)[0]
    assert b[80, 80].min() > 200, "the tip should show at the image centre"
    np.testing.assert_array_equal(a, b)


@pytest.mark.render
def test_a_finite_plane_is_culled_by_its_rectangle_and_an_infinite_one_never():
    # A camera above a finite floor, turned about: the floor drops out of the faces that look away
    # from it, the images stay those of the unculled renderer, and an infinite wall is kept.
    geoms = """
        <geom name="floor" type="plane" size="3 2 0.5" rgba="0.3 0.5 0.3 1"/>
        <geom name="wall" type="plane" size="0 0 0.5" pos="0 6 0" zaxis="0 -1 0" rgba="0.6 0.4 0.3 1"/>
        <geom type="box" size="0.2 0.2 0.2" pos="1 0 0.2" rgba="1 0 0 1"/>"""
    looking_up = np.array([0.0, 1.0, 0.0, 0.0])  # the camera's -z (its view) turned to the world's +z
    quats = [looking_up, *np.random.default_rng(11).normal(size=(5, 4))]
    floor_hidden = 0
    for rows, face_types in _turned_rig(geoms, quats, rig_pos="0 0 0.5"):
        assert rows.tolist() == [0, 2], rows  # the scene's floor and box; the wall is not a culled row
        floor_hidden += int((face_types[:, 0] == mujoco.mjtGeom.mjGEOM_NONE).sum())
    assert floor_hidden > 0

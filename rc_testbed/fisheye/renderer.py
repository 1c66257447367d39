"""FisheyeRenderer: fisheye images at named cameras of any MjModel, headless (EGL).

Per frame: one mjv_updateScene, then for every face of every mount the scene's
OpenGL cameras are pointed along that face and mjr_render draws it into a
framebuffer of the face's own size (rc_testbed.fisheye.face_buffers: a clear that
covers a whole buffer is nearly free on llvmpipe, one of part of a buffer is not);
each face is read back into its place in one atlas, and one cv2.remap through
precomputed tables resamples the atlas into all fisheye images. On llvmpipe the
per-call overhead and the readback dominate small images, so batching every face of
every mount into one atlas is what keeps a 185 deg fisheye near the cost of a single
pinhole frame (see rc_testbed.bench.fisheye). With shadows or MSAA the faces are drawn
in viewports of MuJoCo's one offscreen buffer instead.
Each face also skips the geoms wholly outside its frustum (rc_testbed.fisheye.culling),
which leaves the image unchanged and saves the draws no face would show, and a sky
that depends only on elevation is painted once per fisheye image from a calibrated
table instead of on every face (rc_testbed.fisheye.sky), where alpha says no face drew.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import mujoco
import numpy as np

from rc_testbed import gl
from rc_testbed.fisheye import cube, culling, eye_table, sky
from rc_testbed.fisheye.face_buffers import FaceBuffers
from rc_testbed.fisheye.geom_table import GEOM_FIELD_OFFSETS, GEOM_ITEMSIZE, geom_table
from rc_testbed.fisheye.lens import FisheyeLens

# Plain ints: numpy compares against pybind11 enums ~100x slower.
_NO_GEOM = int(mujoco.mjtGeom.mjGEOM_NONE)
_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
# Geom types whose scene `size` is the half size of a box holding them (a capsule's box
# is longer by its radius); any other type is bounded by its sphere alone.
_BOXED = tuple(
    int(t)
    for t in (
        mujoco.mjtGeom.mjGEOM_BOX,
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_ELLIPSOID,
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
    )
)
_OBJ_GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)
_SKYBOX_FLAG = mujoco.mjtRndFlag.mjRND_SKYBOX
_SHADOW_FLAG = mujoco.mjtRndFlag.mjRND_SHADOW
# The bytes of a geom that say which model geom it is and how big.
_LAYOUT_KEY_FIELDS = (("type", 4), ("objtype", 4), ("objid", 4), ("size", 12), ("modelrbound", 4))
_LAYOUT_KEY_BYTES = np.concatenate(
    [np.arange(GEOM_FIELD_OFFSETS[name], GEOM_FIELD_OFFSETS[name] + n) for name, n in _LAYOUT_KEY_FIELDS]
)
SKY_MODES = ("auto", "mujoco")


def camera_names(model: mujoco.MjModel) -> list[str]:
    """Names of every camera in `model` (unnamed ones as '#<id>')."""
    names = []
    for i in range(model.ncam):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i)
        names.append(name if name else f"#{i}")
    return names


def resolve_mounts(model: mujoco.MjModel, mounts: Sequence[str]) -> list[int]:
    """Camera ids of `mounts`; ValueError naming the model's cameras if one is unknown."""
    if isinstance(mounts, str):
        mounts = [mounts]
    if not mounts:
        raise ValueError("mounts must name at least one camera")
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) for name in mounts]
    unknown = [name for name, i in zip(mounts, ids) if i < 0]
    if unknown:
        raise ValueError(f"unknown camera(s) {unknown}; the model's cameras are {camera_names(model)}")
    return ids


class FisheyeRenderer:
    """Renders a fisheye image at each mount camera; `render(data)` -> uint8 (M, size, size, 3).

    The mount camera's frame is the lens frame (looking along its -z, +y up);
    its fovy is ignored. The model is not modified: quality settings go to the
    renderer's own scene and GL context. Use as a context manager or call close().

    `cull` skips, per face, the model geoms that lie wholly outside the face's
    frustum; it never changes the image, and it switches itself off while the
    scene draws shadows or reflections (which can bring off-screen geoms into view),
    and if this MuJoCo's geom struct is not the layout geom_table expects.

    `sky="auto"` paints the skybox once per image from a table calibrated against
    MuJoCo's own sky when that sky depends on elevation alone (MuJoCo's gradient
    builtin does) and the scene has no MSAA, reflections, fog or model transform;
    otherwise, or with `sky="mujoco"`, MuJoCo draws it on every face. `sky_mode`
    says which: "table", "mujoco" or "none" (the model has no skybox). A frame whose
    scene holds a translucent geom (alpha < 1) has MuJoCo draw the sky even in mode
    "table": the table's sky is painted afterwards, where no face drew, and would cover
    what shows through such a geom.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        mounts: Sequence[str],
        lens: FisheyeLens | None = None,
        quality: str = "fast",
        face_px: int | None = None,
        max_geom: int = 10000,
        cull: bool = True,
        sky: str = "auto",
    ) -> None:
        if sky not in SKY_MODES:
            raise ValueError(f"sky must be one of {SKY_MODES}, got {sky!r}")
        self._gl_context: gl.OpenGLContext | None = None
        self._mjr_context: mujoco.MjrContext | None = None
        self._face_buffers: FaceBuffers | None = None
        self.model = model
        self.mounts = [mounts] if isinstance(mounts, str) else list(mounts)
        self._cam_ids = resolve_mounts(model, self.mounts)
        self.lens = lens if lens is not None else FisheyeLens()
        self.quality = gl.get_quality(quality)
        self.face_px = int(face_px) if face_px else cube.default_face_px(self.lens)

        faces = cube.make_faces(self.lens, self.face_px)
        n = len(self._cam_ids)
        self._viewports, self._atlas_w, self._atlas_h = cube.layout(faces, n)
        map_x, map_y = cube.lookup_tables(self.lens, self._viewports, n)
        # Fixed-point tables make remap about twice as fast as float ones.
        self._map1, self._map2 = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
        self._atlas = np.empty((self._atlas_h, self._atlas_w, 3), np.uint8)
        self._atlas_rgba = np.empty((self._atlas_h, self._atlas_w, 4), np.uint8)
        # Mount-frame ray of every atlas pixel of one mount's row (all rows hold the same).
        row_h = self._atlas_h // n
        rays = cube.atlas_directions(self._viewports, self._atlas_w, self._atlas_h)[:row_h].reshape(-1, 3)
        self._atlas_rays_t = np.ascontiguousarray(rays.T)  # (3, pixels): float32 matmul in row order is fastest
        self._rects = [mujoco.MjrRect(vp.x, vp.y, vp.face.width_px, vp.face.height_px) for vp in self._viewports]
        self._atlas_rect = mujoco.MjrRect(0, 0, self._atlas_w, self._atlas_h)
        # Face orientations per viewport, in the mount frame: (V, 3, 2), columns [forward, up].
        self._face_axes_columns = np.array([np.column_stack([vp.face.forward, vp.face.up]) for vp in self._viewports])
        self._face_mounts = np.array([vp.mount for vp in self._viewports])
        # Each face's frustum (center, width, bottom, top) at unit near distance, float64 as Python
        # multiplied it before (then rounded to float32 by the write).
        self._face_frusta = np.array(
            [[0.5 * (f.a0 + f.a1), 0.5 * (f.a1 - f.a0), f.b0, f.b1] for f in (vp.face for vp in self._viewports)]
        )
        self.cull = bool(cull)
        self._frusta_key: tuple[float, float] | None = None
        self._cull_key: tuple[object, ...] | None = None
        self._cull_cache: tuple[np.ndarray, ...] = ()

        self._scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._geom_table = geom_table(self._scene)
        if self._geom_table is not None:
            # The same buffer as bytes, one row per geom, and as float32 words, flat: one copy keys
            # which geoms the scene holds, one read gathers the culled geoms' centres and axes.
            self._geom_bytes = self._geom_table.view(np.uint8).reshape(-1, GEOM_ITEMSIZE)
            self._geom_words = self._geom_table.view(np.float32).reshape(-1)
            self._geom_types = self._geom_table["type"]
            self._geom_alphas = self._geom_table["rgba"][:, 3]
        # The scene's two GL cameras (eyes): one numpy view of both when their struct is as expected,
        # else their wrappers and vector views, made once (each attribute read builds a new wrapper).
        self._eye_views = eye_table.eye_table(self._scene)
        self._eyes = (self._scene.camera[0], self._scene.camera[1])
        self._eye_vectors = [(eye.pos, eye.forward, eye.up) for eye in self._eyes]
        gl.apply_scene_quality(self._scene, self.quality)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = self._cam_ids[0]

        self._gl_context = gl.create_context(self._atlas_w, self._atlas_h)
        self._mjr_context = self._make_mjr_context(model)
        if not self._mjr_context.offSamples:  # multisampled faces are drawn in the atlas, which resolves them
            self._face_buffers = FaceBuffers(self._viewports, self._atlas_w, self._atlas_h)
            mujoco.mjr_restoreBuffer(self._mjr_context)
        self._sky_lut: np.ndarray | None = None
        self.sky_calibration_error: float | None = None  # levels between orientations' sky tables, when calibrated
        self.sky_mode = self._choose_sky(sky)

    def _make_mjr_context(self, model: mujoco.MjModel) -> mujoco.MjrContext:
        # MjrContext reads MSAA and shadow-map sizes from the model; set them for
        # the context's creation only, so the caller's model stays as it was.
        quality = model.vis.quality
        saved = (quality.offsamples, quality.shadowsize)
        try:
            quality.offsamples = self.quality.offsamples
            quality.shadowsize = self.quality.shadowsize_px
            con = gl.make_mjr_context(model)
        finally:
            quality.offsamples, quality.shadowsize = saved
        # The model's offscreen buffer (visual/global offwidth, offheight) may be
        # smaller than the atlas; grow this context's copy rather than fail.
        if con.offWidth < self._atlas_w or con.offHeight < self._atlas_h:
            mujoco.mjr_resizeOffscreen(max(con.offWidth, self._atlas_w), max(con.offHeight, self._atlas_h), con)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
        gl.skip_sky_mipmaps(con, model, self.face_px)
        if con.offWidth < self._atlas_w or con.offHeight < self._atlas_h:
            raise RuntimeError(
                f"offscreen buffer is {con.offWidth}x{con.offHeight} px but the fisheye atlas needs "
                f"{self._atlas_w}x{self._atlas_h}; set <visual><global offwidth='{self._atlas_w}' "
                f"offheight='{self._atlas_h}'/></visual> in the model or use fewer mounts"
            )
        return con

    @property
    def atlas_shape(self) -> tuple[int, int]:
        """(height, width) px of the offscreen atlas holding every face."""
        return self._atlas_h, self._atlas_w

    def intrinsics(self) -> dict[str, Any]:
        return self.lens.intrinsics()

    def render_atlas(self, data: mujoco.MjData) -> np.ndarray:
        """Draw every face of every mount and read the atlas back, (H, W, 3) uint8, bottom row first.

        With `sky_mode == "table"` the sky is painted from the table where no face drew.
        """
        self._check_open()
        rot = data.cam_xmat[self._cam_ids].reshape(-1, 3, 3)  # (M, 3, 3), columns = camera axes
        pos = data.cam_xpos[self._cam_ids]
        mujoco.mjv_updateScene(
            self.model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        self._draw_atlas(rot, pos, sky_in_faces=self._sky_lut is None or self._scene_has_translucent_geoms())
        return self._atlas

    def _scene_has_translucent_geoms(self) -> bool:
        """Whether the updated scene holds a geom with alpha < 1. mjr_render draws those (alpha
        below 0.995) after the opaque ones, blended and without writing depth, so a sky painted
        afterwards where no face drew would cover them instead of showing through them."""
        ngeom = self._scene.ngeom
        return bool(ngeom) and float(self._geom_alphas[:ngeom].min()) < 1.0

    def _check_open(self) -> None:
        if self._mjr_context is None:
            raise RuntimeError("FisheyeRenderer.render() called after close(); create a new renderer")
        assert self._gl_context is not None  # freed only after the MjrContext
        self._gl_context.make_current()

    def _near_far(self) -> tuple[float, float]:
        extent = self.model.stat.extent
        return float(self.model.vis.map.znear * extent), float(self.model.vis.map.zfar * extent)

    def _draw_atlas(self, rot: np.ndarray, pos: np.ndarray, sky_in_faces: bool) -> None:
        """Draw the updated scene's faces for mounts at (rot, pos) and read colour (and depth) back."""
        scene = self._scene
        near, far = self._near_far()
        # World-frame forward/up of every face: mount rotation times face axes.
        axes = np.matmul(rot[self._face_mounts], self._face_axes_columns)  # (V, 3, 2): one call, not two einsums
        # Every face's GL camera, (V, 13) words of an mjvGLCamera: pos, forward, up, then its frustum at `near`.
        cameras = np.concatenate(
            [pos[self._face_mounts], axes[:, :, 0], axes[:, :, 1], self._face_frusta * near], axis=1
        ).astype(np.float32)
        culled = self._face_geom_types(rot, pos, near, far)
        # MuJoCo's shadow pass rebinds its own buffer mid-render: with shadows, faces go to the atlas.
        face_buffers = None if scene.flags[_SHADOW_FLAG] else self._face_buffers
        sky_flag = scene.flags[_SKYBOX_FLAG]
        scene.flags[_SKYBOX_FLAG] = sky_flag and sky_in_faces
        try:
            self._render_faces(scene, cameras, near, far, culled, face_buffers)
        finally:
            scene.flags[_SKYBOX_FLAG] = sky_flag
            if culled is not None:
                self._set_geom_types(culled[0], culled[1])  # leave the scene as mjv_updateScene made it
        con = self._mjr_context
        assert con is not None  # _check_open ran
        if face_buffers is not None:
            face_buffers.read_into(self._atlas_rgba)
        elif con.offSamples:  # mjr_readPixels resolves MSAA first; the table sky never runs with it
            mujoco.mjr_readPixels(self._atlas, None, self._atlas_rect, con)
            return
        else:
            gl.read_offscreen_rgba(con, self._atlas_rgba)
        cv2.cvtColor(self._atlas_rgba, cv2.COLOR_RGBA2RGB, dst=self._atlas)
        if not sky_in_faces:
            self._paint_sky(rot)

    # -- the sky ---------------------------------------------------------------------------

    def _choose_sky(self, sky_option: str) -> str:
        """'table' (and fit self._sky_lut), 'mujoco' or 'none'; see the class docstring."""
        model, scene = self.model, self._scene
        has_skybox = bool(np.any(model.tex_type == mujoco.mjtTexture.mjTEXTURE_SKYBOX))
        if not has_skybox or not scene.flags[_SKYBOX_FLAG]:
            return "none"
        if (
            sky_option == "mujoco"
            or self._geom_table is None  # it watches the scene for translucent geoms
            or self.quality.offsamples  # MSAA blends edges with the empty background
            or scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION]
            or scene.flags[mujoco.mjtRndFlag.mjRND_FOG]
            or scene.enabletransform
        ):
            return "mujoco"
        self._check_open()
        mujoco.mjv_updateScene(
            model, mujoco.MjData(model), self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, scene
        )
        scene.ngeom = 0  # nothing but the skybox, which mjr_render draws from the model
        covered = np.linalg.norm(self._atlas_rays_t, axis=0) > 0  # atlas pixels some face draws
        samples = [self._sky_samples(sky.level_mount(yaw, pitch), covered) for yaw, pitch in sky.CALIBRATION_MOUNTS]
        self.sky_calibration_error = sky.tables_agree([sky.fit_sky_table(z, c) for z, c in samples])
        if self.sky_calibration_error > sky.AGREE_LEVELS:
            return "mujoco"  # the sky varies with azimuth: only MuJoCo can draw it
        table, _ = sky.fit_sky_table(np.concatenate([z for z, _ in samples]), np.concatenate([c for _, c in samples]))
        self._sky_lut = sky.lookup_table(table)
        return "table"

    def _sky_samples(self, mount_rot: np.ndarray, covered: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(world z, colour) of the `covered` atlas pixels of every mount, all mounts at `mount_rot`.

        The scene must hold no geoms, so that the atlas shows MuJoCo's sky alone.
        """
        n_mounts = len(self._cam_ids)
        self._draw_atlas(np.repeat(mount_rot[None], n_mounts, axis=0), np.zeros((n_mounts, 3)), sky_in_faces=True)
        colours = self._atlas.reshape(n_mounts, -1, 3)[:, covered].reshape(-1, 3)
        z = np.tile(mount_rot[2] @ self._atlas_rays_t[:, covered], n_mounts)  # row 2 of R: world z in mount coordinates
        return z, colours

    def _paint_sky(self, rot: np.ndarray) -> None:
        """Paint the table sky into the atlas pixels no face drew on, for mounts at `rot` (M, 3, 3)."""
        # 255 where alpha kept its clear value: no face drew there. OpenCV takes a scalar src2; its stubs list
        # arrays only.
        empty = cv2.compare(cv2.extractChannel(self._atlas_rgba, 3), 0, cv2.CMP_EQ)  # type: ignore[call-overload]
        up_in_mounts = rot[:, 2, :].astype(np.float32)  # row 2 of R: world z in mount coordinates
        z = (up_in_mounts @ self._atlas_rays_t).reshape(self._atlas_h, self._atlas_w)  # world z of each ray
        assert self._sky_lut is not None  # painted only in sky mode "table", which set it
        cv2.copyTo(sky.sky_image(self._sky_lut, z), empty, self._atlas)

    def _render_faces(
        self,
        scene: mujoco.MjvScene,
        cameras: np.ndarray,
        near: float,
        far: float,
        culled: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        face_buffers: FaceBuffers | None,
    ) -> None:
        """One mjr_render per viewport, each with its face's camera (a row of `cameras`) and (if
        culling) geom types, into the face's own buffer if given, else into its viewport of the atlas."""
        # Both eyes get the same camera: mjr_render averages them in mono.
        views = self._eye_views
        if views is not None:
            floats, ints = views
            floats[:, eye_table.NEAR], floats[:, eye_table.FAR], ints[:, eye_table.ORTHOGRAPHIC] = near, far, 0
        else:
            for eye in self._eyes:
                eye.frustum_near, eye.frustum_far, eye.orthographic = near, far, 0
        rects = self._rects if face_buffers is None else face_buffers.rects
        for v, rect in enumerate(rects):
            if views is not None:
                views[0][:, eye_table.POSE_AND_FRUSTUM] = cameras[v]
            else:
                self._write_eyes(cameras[v])
            if culled is not None:
                self._set_geom_types(culled[0], culled[2][v])
            if face_buffers is not None:
                face_buffers.bind(v)  # mjr_render binds the context's own buffer again as it returns
            mujoco.mjr_render(rect, scene, self._mjr_context)

    def _write_eyes(self, camera: np.ndarray) -> None:
        """Write one face's camera (13 words, as in `cameras`) into both eyes through the bindings."""
        for eye, (eye_pos, eye_forward, eye_up) in zip(self._eyes, self._eye_vectors):
            eye_pos[:], eye_forward[:], eye_up[:] = camera[0:3], camera[3:6], camera[6:9]
            eye.frustum_center, eye.frustum_width, eye.frustum_bottom, eye.frustum_top = map(float, camera[9:13])

    def _face_geom_types(
        self, rot: np.ndarray, pos: np.ndarray, near: float, far: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(the scene rows of the culled geoms (G,), their own types (G,), the types to draw them
        with in each viewport (V, G)): mjGEOM_NONE where a face cannot show a geom, else its own type.
        None when not culling. Every other geom of the scene is drawn in every face.

        Each face's frustum planes are brought into the world frame (30 planes a mount) rather
        than every geom into the mount's frame: the same test in fewer numpy calls.
        """
        scene = self._scene
        flags = scene.flags
        if (
            not self.cull
            or self._geom_table is None
            or flags[mujoco.mjtRndFlag.mjRND_SHADOW]
            or flags[mujoco.mjtRndFlag.mjRND_REFLECTION]
            or scene.enabletransform
        ):
            return None
        rows, own_types, radii, half_sizes, gather = self._cull_layout(scene.ngeom, far)
        if not len(own_types):
            return None  # nothing the faces could skip
        # The culled geoms' centres and box axes as culling.geom_columns, in one read of the scene.
        columns = self._geom_words[gather].astype(float)
        normals, offsets = self._face_planes(near, far)
        # A mount-frame plane n.q + o is (R n).x + o - (R n).p in the world (R's columns are the
        # mount's axes), so the geoms stay where the scene has them; every mount's at once.
        world_normals = np.matmul(normals.reshape(-1, 3), rot.transpose(0, 2, 1))  # (M, F*6, 3)
        world_offsets = offsets.reshape(-1) - np.matmul(world_normals, pos[:, :, None])[..., 0]
        visible = culling.columns_visible(
            world_normals.reshape(-1, 6, 3), world_offsets.reshape(-1, 6), columns, half_sizes, radii
        )  # (V, G): viewports are mount by mount, faces in the same order within each
        face_types = np.where(visible, own_types, _NO_GEOM).astype(np.int32)
        return rows, own_types, face_types

    def _face_planes(self, near: float, far: float) -> tuple[np.ndarray, np.ndarray]:
        """Frustum planes of one mount's faces in the mount frame, (F, 6, 3) normals and (F, 6) offsets (cached)."""
        if self._frusta_key != (near, far):
            faces = [vp.face for vp in self._viewports if vp.mount == 0]
            forward = np.array([f.forward for f in faces], float)
            up = np.array([f.up for f in faces], float)
            extents = np.array([[f.a0, f.a1, f.b0, f.b1] for f in faces], float)
            self._frusta = culling.frustum_planes(forward, up, extents, near, far)
            self._frusta_key = (near, far)
        return self._frusta

    def _cull_layout(self, ngeom: int, far: float) -> tuple[np.ndarray, ...]:
        """(the scene rows of the culled geoms, their types, their padded radii, their padded box
        half sizes as culling.half_size_matrix (3G, G), and the flat indices into the scene's geom
        words that read their culling.geom_columns (3, 4G)).

        Only the model's own bounded geoms are culled: by modelrbound about pos and, for the
        primitive shapes, by the box their size describes; a finite plane by its rectangle
        alone (the floor in a face that looks up: its test adds a column to the same matrix
        products, where a test of its own cost what skipping its draw saved). Infinite planes
        are drawn in every face, and so are decorations, sites and the rest. Which geoms
        those are changes only when the scene's list does (their type, object and size bytes),
        so the answer is kept.
        """
        key = (self._geom_bytes[:ngeom, _LAYOUT_KEY_BYTES].tobytes(), far)
        if self._cull_key != key:
            assert self._geom_table is not None  # culling needs the table
            table = self._geom_table[:ngeom]
            types, objtypes, objids, rbounds = table["type"], table["objtype"], table["objid"], table["modelrbound"]
            sizes = table["size"]
            finite_plane = (types == _PLANE) & (sizes[:, 0] > 0) & (sizes[:, 1] > 0)  # size 0: infinite that way
            bounded = ((types != _PLANE) & (rbounds > 0)) | finite_plane
            rows = np.flatnonzero((objtypes == _OBJ_GEOM) & (objids >= 0) & bounded)
            culled_types = types[rows].astype(np.int32)
            planes = culled_types == _PLANE
            radii = np.where(planes, np.inf, rbounds[rows])  # a plane's rbound is 0: its rectangle decides
            half_sizes = sizes[rows].astype(float)
            half_sizes[planes, 2] = 0.0  # a plane's size[2] is its grid spacing: it is flat
            half_sizes[culled_types == _CAPSULE, 2] += half_sizes[culled_types == _CAPSULE, 0]  # the end caps
            unboxed = ~np.isin(culled_types, _BOXED + (_PLANE,))
            half_sizes[unboxed] = radii[unboxed, None]  # a cube around the sphere: the sphere decides
            # The scene stores float32: pad the bounds by far more than its rounding.
            pad = (1.0 + 1e-4, 1e-6 * far)
            padded = culling.half_size_matrix(half_sizes * pad[0] + pad[1])
            self._cull_cache = (rows, culled_types, radii * pad[0] + pad[1], padded, self._columns_gather(rows))
            self._cull_key = key
        return self._cull_cache

    def _columns_gather(self, rows: np.ndarray) -> np.ndarray:
        """Flat indices into self._geom_words that read culling.geom_columns of the geoms in `rows`:
        row i holds coordinate i of every centre, then of every box axis (mat's column), geom by geom."""
        words = GEOM_ITEMSIZE // 4
        starts = rows[:, None] * words  # (G, 1)
        pos, mat = GEOM_FIELD_OFFSETS["pos"] // 4, GEOM_FIELD_OFFSETS["mat"] // 4
        # mat is row-major: coordinate i of axis (column) j is mat[3 i + j].
        return np.stack(
            [
                np.concatenate([(starts + pos + i).ravel(), (starts + mat + 3 * i + np.arange(3)).ravel()])
                for i in range(3)
            ]
        )

    def _set_geom_types(self, rows: np.ndarray, types: np.ndarray) -> None:
        """Write `types` into the scene's geoms `rows` (mjr_render draws nothing for mjGEOM_NONE)."""
        assert self._geom_table is not None  # only culling writes types, and it needs the table
        self._geom_types[rows] = types

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """Fisheye images of all mounts for `data`: uint8 (len(mounts), size, size, 3), row 0 at the top."""
        atlas = self.render_atlas(data)
        out = cv2.remap(atlas, self._map1, self._map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        n = self.lens.size
        return out.reshape(len(self._cam_ids), n, n, 3)

    def close(self) -> None:
        """Free the GL resources; render() raises afterwards. Safe to call twice."""
        if self._mjr_context is not None:
            if self._gl_context is not None:
                self._gl_context.make_current()
            if self._face_buffers is not None:
                self._face_buffers.free()
                self._face_buffers = None
            self._mjr_context.free()
            self._mjr_context = None
        if self._gl_context is not None:
            self._gl_context.free()
            self._gl_context = None

    def __enter__(self) -> FisheyeRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown may have torn GL down already
            pass

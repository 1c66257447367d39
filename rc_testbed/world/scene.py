"""Scenes of N identical cars on the circuit, built in code with `mujoco.MjSpec`.

Every car is the same `assets/rc_car/rc_car.xml`, attached under the prefix
`car{i}/` with its own paint; nothing is copied as XML text. The floor carries
the rasterised track (see track_texture.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from rc_testbed import paths
from rc_testbed.world import names
from rc_testbed.world.commands import DriveTrainConfig
from rc_testbed.world.track import LANE_INNER, LANE_OUTER, Track, TrackConfig, centerline, lane_center_offset
from rc_testbed.world.track_texture import floor_extent_m, rasterize_track

# Red and blue as the paper's two cars, then more distinct colours for larger fleets.
CAR_COLORS = (
    (0.80, 0.08, 0.08, 1.0),
    (0.10, 0.25, 0.85, 1.0),
    (0.95, 0.75, 0.10, 1.0),
    (0.10, 0.70, 0.30, 1.0),
    (0.60, 0.20, 0.70, 1.0),
    (0.95, 0.45, 0.05, 1.0),
)


@dataclass(frozen=True)
class SceneConfig:
    """What a scene contains. `n_cars` identical cars on `track` (the rectangle or a layout)."""

    track: Track = field(default_factory=TrackConfig)
    n_cars: int = 2
    texture_px_per_m: float = 40.0  # floor texture resolution (2.5 cm per texel)
    texture_seed: int = 0
    offscreen_px: int = 1024  # offscreen framebuffer side, room for many fisheye faces

    def __post_init__(self) -> None:
        if not 1 <= self.n_cars <= len(CAR_COLORS):
            raise ValueError(f"n_cars must be in 1..{len(CAR_COLORS)}, got {self.n_cars}")


def load_car_spec(rgba: Sequence[float] = CAR_COLORS[0]) -> mujoco.MjSpec:
    """A fresh spec of the car model with its paint set to `rgba`."""
    spec = mujoco.MjSpec.from_file(str(paths.asset(names.CAR_MODEL_FILE)))
    spec.material(names.CAR_PAINT_MATERIAL).rgba = list(rgba)
    return spec


def build_spec(config: SceneConfig = SceneConfig()) -> mujoco.MjSpec:
    """The scene as an editable spec (tasks add obstacles or sensors before compiling)."""
    spec = mujoco.MjSpec()
    spec.modelname = "rc_track"
    car_template = load_car_spec()
    spec.option.timestep = car_template.option.timestep
    spec.option.integrator = car_template.option.integrator
    spec.option.cone = car_template.option.cone
    spec.visual.global_.offwidth = config.offscreen_px
    spec.visual.global_.offheight = config.offscreen_px
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.4, 0.4, 0.4]
    spec.stat.extent = 10.0
    # Coarser tessellation of tyres and rims: halves the triangles per fisheye face,
    # which doubles software-GL frame rates (measured: 2 mounts 21 -> 47 fps under load)
    # at no visible cost at 160 px. gl.apply_render_quality("quality") restores it.
    spec.visual.quality.numslices = 12
    spec.visual.quality.numstacks = 6
    _add_floor(spec, config)
    _add_sky_and_light(spec)
    for index in range(config.n_cars):
        car = load_car_spec(CAR_COLORS[index])
        frame = spec.worldbody.add_frame()
        frame.attach_body(car.body(names.CAR_BODY), names.car_prefix(index), "")
    return spec


def build_model(config: SceneConfig = SceneConfig()) -> mujoco.MjModel:
    """Compile the scene and add its `home` keyframe (cars spread over both lanes)."""
    spec = build_spec(config)
    model = spec.compile()
    return add_home_key(spec, model, config)


def add_home_key(spec: mujoco.MjSpec, model: mujoco.MjModel, config: SceneConfig) -> mujoco.MjModel:
    """Recompile `spec` with a `home` keyframe: car i on the bottom straight, lanes alternating."""
    data = mujoco.MjData(model)
    for index in range(config.n_cars):
        lane = LANE_INNER if index % 2 == 0 else LANE_OUTER
        x, y, yaw = pose_on_track(config.track, s=-1.5 * index, d=lane_center_offset(config.track, lane))
        set_car_pose(model, data, index, x, y, yaw)
    key = spec.add_key()
    key.name = names.HOME_KEY
    key.qpos = data.qpos.tolist()
    return spec.compile()


def _add_floor(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    image = rasterize_track(config.track, config.texture_px_per_m, config.texture_seed)
    # MuJoCo puts a 2D texture's first row at the plane's +y edge, as rasterize_track does.
    # The rectangle's floor has always been uploaded flipped, so mirrored in y; its
    # geometry is symmetric in y, only the dash phase and the grain differ, and it stays
    # so that its renders (and the datasets and policies made from them) are unchanged.
    if isinstance(config.track, TrackConfig):
        image = np.flipud(image)
    height, width, _ = image.shape
    texture = spec.add_texture()
    texture.name = "track_texture"
    texture.type = mujoco.mjtTexture.mjTEXTURE_2D
    texture.width, texture.height, texture.nchannel = width, height, 3
    texture.data = np.ascontiguousarray(image).tobytes()
    material = spec.add_material()
    material.name = "track_material"
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "track_texture"
    material.texrepeat = [1, 1]
    material.texuniform = False
    material.specular = 0.1
    material.reflectance = 0.0
    half_x, half_y = floor_extent_m(config.track)
    floor = spec.worldbody.add_geom()
    floor.name = names.FLOOR_GEOM
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    # The third size is the render grid spacing: a fine grid costs ~100k triangles per face.
    floor.size = [half_x, half_y, 2.0]
    floor.material = "track_material"
    floor.friction = [1.0, 0.005, 0.0001]


def _add_sky_and_light(spec: mujoco.MjSpec) -> None:
    sky = spec.add_texture()
    sky.name = "sky"
    sky.type = mujoco.mjtTexture.mjTEXTURE_SKYBOX
    sky.builtin = mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
    sky.rgb1 = [0.55, 0.65, 0.80]
    sky.rgb2 = [0.15, 0.15, 0.18]
    # 128 texels over 90 deg: a smooth gradient needs no more, and at about one
    # texel per fisheye-face pixel the renderer can skip the sky's mipmaps.
    sky.width = sky.height = 128
    light = spec.worldbody.add_light()
    light.name = "sun"
    light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    light.pos = [0, 0, 20]
    light.dir = [0.3, 0.2, -1.0]
    light.diffuse = [0.7, 0.7, 0.7]
    light.castshadow = False  # shadows cost ~15x on software GL; gl.apply_render_quality turns them on


def pose_on_track(track: Track, s: float, d: float) -> tuple[float, float, float]:
    """World pose (x, y, yaw) of a car at arc length `s` and lateral offset `d`, facing forward."""
    x, y, heading, _ = centerline(track, s, d)
    return float(x), float(y), float(heading)


@dataclass(frozen=True)
class CarHandles:
    """Indices of one car's elements in a compiled scene."""

    index: int
    body_id: int
    qpos_adr: int  # first of 7 root qpos entries (x, y, z, qw, qx, qy, qz)
    qvel_adr: int  # first of 6 root qvel entries (linear world, angular local)
    actuator_ids: tuple[int, ...]
    steer_act_adr: tuple[int, int]  # activation (set-point) of each steering servo, in MjData.act
    geom_ids: frozenset[int]
    fisheye_camera: str
    chase_camera: str


def car_handles(model: mujoco.MjModel, index: int) -> CarHandles:
    """Look up car `index`'s elements by name (raises KeyError naming what is missing)."""
    name: Callable[[str], str] = lambda element: names.car_name(index, element)  # noqa: E731
    body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name(names.CAR_BODY))
    if body_id < 0:
        raise KeyError(f"scene has no car {index} (no body {name(names.CAR_BODY)!r})")
    joint_id = model.body_jntadr[body_id]
    actuators = tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name(a)) for a in names.CAR_ACTUATORS)
    subtree = {b for b in range(model.nbody) if _is_descendant(model, b, body_id)}
    geoms = frozenset(g for g in range(model.ngeom) if model.geom_bodyid[g] in subtree)
    return CarHandles(
        index=index,
        body_id=body_id,
        qpos_adr=int(model.jnt_qposadr[joint_id]),
        qvel_adr=int(model.jnt_dofadr[joint_id]),
        actuator_ids=actuators,
        steer_act_adr=(int(model.actuator_actadr[actuators[0]]), int(model.actuator_actadr[actuators[1]])),
        geom_ids=geoms,
        fisheye_camera=name(names.CAR_FISHEYE_CAMERA),
        chase_camera=name(names.CAR_CHASE_CAMERA),
    )


def count_cars(model: mujoco.MjModel) -> int:
    count = 0
    while mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names.car_name(count, names.CAR_BODY)) >= 0:
        count += 1
    return count


def _is_descendant(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return False


def set_car_pose(
    model: mujoco.MjModel, data: mujoco.MjData, index: int, x: float, y: float, yaw: float, speed_mps: float = 0.0
) -> None:
    """Place car `index` on the floor at (x, y) facing `yaw`, rolling forward at `speed_mps`."""
    h = car_handles(model, index)
    rest_height = model.body_pos[h.body_id][2]
    data.qpos[h.qpos_adr : h.qpos_adr + 7] = [x, y, rest_height, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
    data.qvel[h.qvel_adr : h.qvel_adr + 6] = [speed_mps * np.cos(yaw), speed_mps * np.sin(yaw), 0, 0, 0, 0]
    # Wheels spin to match the ground speed, so a moving start has no slip transient.
    for joint in names.CAR_SPIN_JOINTS:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, names.car_name(index, joint))
        data.qvel[model.jnt_dofadr[jid]] = speed_mps / DriveTrainConfig().wheel_radius_m


def car_pose(data: mujoco.MjData, handles: CarHandles) -> tuple[float, float, float]:
    """World (x, y, yaw) of a car's chassis."""
    a = handles.qpos_adr
    x, y, _, w, qx, qy, qz = data.qpos[a : a + 7].tolist()  # floats: one read, no numpy scalars
    yaw = math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return x, y, yaw


def forward_speed(vx: float, vy: float, yaw: float) -> float:
    """A world-frame velocity's component along the heading `yaw` (m/s)."""
    return vx * math.cos(yaw) + vy * math.sin(yaw)


def car_forward_speed(data: mujoco.MjData, handles: CarHandles) -> float:
    """Chassis velocity along its heading (m/s, negative when reversing)."""
    _, _, yaw = car_pose(data, handles)
    a = handles.qvel_adr
    vx, vy = data.qvel[a : a + 2].tolist()
    return forward_speed(vx, vy, yaw)

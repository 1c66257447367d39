"""Arena domain: obstacle avoidance with three distance sensors (the student report's game).

A walled square arena holds the ego car (car0) with three MuJoCo `rangefinder`
sensors on its bumper (left +45 deg, centre, right -45 deg), three obstacles of
different sizes gliding at random speeds from random places and bouncing off the
walls (mocap bodies moved kinematically once per control step), and one more car
(car1) driven by a scripted wanderer as a moving obstacle. Everything random is
drawn from the episode's random state (`task.random`).

Actions
  | index | meaning  | range   | unit                                                  |
  |-------|----------|---------|-------------------------------------------------------|
  | 0     | steering | [-1, 1] | receiver PWM; +1 = full left lock (0.38 rad)          |
  | 1     | throttle | [-1, 1] | receiver PWM; +1 = 6.7 m/s, <0 brakes then reverses    |

Observations (`OrderedDict`)
  | key            | shape  | unit           | meaning                                                  |
  |----------------|--------|----------------|----------------------------------------------------------|
  | speed          | (1,)   | m/s            | along the heading, negative when reversing                |
  | pose           | (3,)   | m, rad         | x, y, yaw in the world frame (arena centred on the origin) |
  | progress       | (1,)   | m              | distance driven forward since the start (signed odometer: reversing subtracts) |
  | others_ego_frame | (1, 4) | m, m, m/s, rad | car1 in the ego frame: ahead, left, its speed, relative yaw (only with `other_car`) |
  | rangefinder    | (3,)   | m              | left, centre, right ray lengths in [0, rangefinder_max_m]; a miss reads the max (with `rangefinder_beam_deg` > 0: each sensor's nearest hit over its beam) |
  | fisheye        | (160,160,3) | uint8     | only with `pixels=True`                                   |

Reward per step (terms in `task.reward_terms`):
  distance_per_m * forward distance this step (m, signed)
  + survival_bonus            while not touching anything
  - crash_penalty             on the step a contact begins (ends the episode by default)

Ends
  crashed      the ego touches a wall, an obstacle or car1 (terminal, discount 0),
               unless `end_on_crash=False`: then the episode goes on, the contact is
               counted in `task.crash_count` and the car may reverse out, as the
               report's car does
  immobilized  the ego stayed within `immobilized_radius_m` for `immobilized_after_s`
               (terminal, discount 0)
  time_up      the time limit (discount 1)

Rangefinder rays are horizontal 8.5 cm above the floor; a ray that reaches the
floor (the car pitching under braking) counts as a miss, so the sensors see
walls, obstacles and cars only, like the report's 2D "arms".

Commands reach both cars through the vehicle interface (`interface`, `latency_s`),
as in every task.

Version history
  v1 (0.2.0): commands pass through the vehicle interface (default: the paper's car);
              `lateral_offset` and `heading_error` (always 0 here) removed; `others`
              renamed `others_ego_frame` (it is ego-frame x, y, not the track frame).
  v0 (0.1.0): first release.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import mujoco
import numpy as np
from dm_env import specs

from rc_testbed.drivers.base import clean_output
from rc_testbed.suite.base import CONTROL_TIMESTEP_S, CommonConfig, RCTask
from rc_testbed.suite.physics import RCPhysics
from rc_testbed.suite.registry import TaskKind
from rc_testbed.world import names
from rc_testbed.world.fleet import CarState
from rc_testbed.world.scene import SceneConfig, build_spec, car_forward_speed, car_pose, set_car_pose
from rc_testbed.world.track import TrackConfig, wrap_angle

# Every MJCF name this module adds to the scene.
WALL_NAMES = ("wall_north", "wall_south", "wall_east", "wall_west")
OBSTACLE_BODY = "obstacle{}"
OBSTACLE_GEOM = "obstacle{}_geom"
RANGE_SENSORS = ("ego_range_left", "ego_range_center", "ego_range_right")
OVERHEAD_CAMERA = "overhead"
ARENA_FLOOR_MATERIAL = "arena_floor"
OBSTACLE_SHAPES = ("cylinder", "box")
# A ray ending below this height hit the floor, not an object.
FLOOR_HIT_HEIGHT_M = 0.01


@dataclass(frozen=True)
class ObstacleAvoidConfig:
    """`arena/obstacle_avoid`: drive as far as possible without touching anything."""

    arena_size_m: float = 12.0  # inner side of the square arena
    wall_height_m: float = 0.3
    wall_thickness_m: float = 0.1
    n_obstacles: int = 3
    obstacle_radii_m: tuple[float, ...] = (0.2, 0.35, 0.5)  # cycled over the obstacles; box: half side
    obstacle_shapes: tuple[str, ...] = ("cylinder", "box", "cylinder")  # cycled; boxes stay axis-aligned
    obstacle_height_m: float = 0.4
    obstacle_speed_mps: tuple[float, float] = (0.2, 1.0)  # each obstacle's speed, uniform in this range
    other_car: bool = True  # car1, a scripted wanderer
    other_throttle: float = 0.3  # car1's throttle (about 2 m/s)
    other_steer_noise: float = 0.25  # std of car1's steering random walk per control step
    rangefinder_max_m: float = 5.0  # readings are clipped here; a miss reads this
    rangefinder_noise_m: float = 0.0  # std of Gaussian noise added to each reading
    # Full opening angle of each sensor's beam. 0: one thin ray (the report's "arm"); a real
    # ultrasonic ranger (HC-SR04 class) answers with the nearest echo in a cone of ~15-30 deg.
    rangefinder_beam_deg: float = 0.0
    rangefinder_beam_rays: int = 5  # horizontal rays spread evenly over a beam; its reading is their minimum
    start_margin_m: float = 1.5  # the ego starts at least this far from the walls
    spawn_clearance_m: float = 1.5  # obstacles and car1 start at least this far from the ego (surface gap)
    start_speed_mps: float = 0.0
    end_on_crash: bool = True  # False: contacts are counted and the car may reverse out
    immobilized_after_s: float = 3.0  # end as immobilized after this long without moving
    immobilized_radius_m: float = 0.1  # "not moved": stayed within this distance
    distance_per_m: float = 1.0  # reward weight of the forward distance
    survival_bonus: float = 0.05  # reward per control step without contact
    crash_penalty: float = 10.0  # reward cost of a crash (once per contact onset)
    track: TrackConfig = field(default_factory=TrackConfig)  # unused by the arena; the Fleet needs one
    common: CommonConfig = field(default_factory=lambda: CommonConfig(time_limit_s=60.0))

    def __post_init__(self):
        # TOML and JSON give lists; keep the frozen config hashable and comparable.
        for name in ("obstacle_radii_m", "obstacle_shapes", "obstacle_speed_mps"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if self.common.agents != 1:
            raise ValueError(f"arena/obstacle_avoid has one acting car, got agents={self.common.agents}")
        if self.n_obstacles < 0 or (self.n_obstacles and not self.obstacle_radii_m):
            raise ValueError("n_obstacles must be >= 0 and obstacle_radii_m non-empty")
        bad = [s for s in self.obstacle_shapes if s not in OBSTACLE_SHAPES]
        if bad or not self.obstacle_shapes:
            raise ValueError(f"obstacle_shapes must be from {OBSTACLE_SHAPES}, got {self.obstacle_shapes}")
        lo, hi = self.obstacle_speed_mps
        if not 0 <= lo <= hi:
            raise ValueError(
                f"obstacle_speed_mps must be (min, max) with 0 <= min <= max, got {self.obstacle_speed_mps}"
            )
        if not 0.0 <= self.rangefinder_beam_deg < 90.0 or self.rangefinder_beam_rays < 2:
            raise ValueError(
                "rangefinder_beam_deg must be in [0, 90) and rangefinder_beam_rays >= 2, got "
                f"{self.rangefinder_beam_deg} and {self.rangefinder_beam_rays}"
            )
        if 2 * self.start_margin_m >= self.arena_size_m:
            raise ValueError("start_margin_m leaves no room to start in the arena")

    @property
    def half_m(self) -> float:
        """Half the inner side: walls' inner faces are at +-half_m."""
        return 0.5 * self.arena_size_m

    def radii(self) -> np.ndarray:
        return np.array([self.obstacle_radii_m[i % len(self.obstacle_radii_m)] for i in range(self.n_obstacles)])

    def shapes(self) -> list[str]:
        return [self.obstacle_shapes[i % len(self.obstacle_shapes)] for i in range(self.n_obstacles)]

    @property
    def n_cars(self) -> int:
        return 2 if self.other_car else 1


# ----- scene ---------------------------------------------------------------------
def build_arena_spec(config: ObstacleAvoidConfig) -> mujoco.MjSpec:
    """The arena as an editable spec: plain floor, walls, mocap obstacles, ego rangefinders, overhead camera."""
    # A coarse track texture: build_spec always paints one, the arena replaces the material.
    spec = build_spec(SceneConfig(track=config.track, n_cars=config.n_cars, texture_px_per_m=1.0))
    spec.modelname = "rc_arena"
    checker = spec.add_texture()
    checker.name = "arena_checker"
    checker.type = mujoco.mjtTexture.mjTEXTURE_2D
    checker.builtin = mujoco.mjtBuiltin.mjBUILTIN_CHECKER
    checker.rgb1, checker.rgb2 = [0.42, 0.42, 0.44], [0.36, 0.36, 0.38]
    checker.width = checker.height = 256
    material = spec.add_material()
    material.name = ARENA_FLOOR_MATERIAL
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "arena_checker"
    material.texrepeat = [config.arena_size_m / 2, config.arena_size_m / 2]  # 1 m squares
    floor = spec.geom(names.FLOOR_GEOM)
    floor.size = [config.half_m + 1.0, config.half_m + 1.0, 0.05]
    floor.material = ARENA_FLOOR_MATERIAL

    h, t, z = config.half_m, config.wall_thickness_m, config.wall_height_m
    length = h + t
    for name, pos, size in (
        ("wall_north", [0, h + t / 2, z / 2], [length, t / 2, z / 2]),
        ("wall_south", [0, -h - t / 2, z / 2], [length, t / 2, z / 2]),
        ("wall_east", [h + t / 2, 0, z / 2], [t / 2, length, z / 2]),
        ("wall_west", [-h - t / 2, 0, z / 2], [t / 2, length, z / 2]),
    ):
        wall = spec.worldbody.add_geom()
        wall.name, wall.type, wall.pos, wall.size = name, mujoco.mjtGeom.mjGEOM_BOX, pos, size
        wall.rgba = [0.75, 0.72, 0.65, 1]

    colors = ((0.15, 0.35, 0.9, 1), (0.1, 0.6, 0.8, 1), (0.3, 0.2, 0.8, 1))
    for i, (radius, shape) in enumerate(zip(config.radii(), config.shapes())):
        # Parked outside the arena until the episode places them.
        body = spec.worldbody.add_body(name=OBSTACLE_BODY.format(i), mocap=True, pos=[h + 5 + 2 * i, h + 5, 0])
        geom = body.add_geom()
        geom.name = OBSTACLE_GEOM.format(i)
        half_z = config.obstacle_height_m / 2
        if shape == "cylinder":
            geom.type, geom.size = mujoco.mjtGeom.mjGEOM_CYLINDER, [radius, half_z, 0]
        else:
            geom.type, geom.size = mujoco.mjtGeom.mjGEOM_BOX, [radius, radius, half_z]
        geom.pos = [0, 0, half_z]
        geom.rgba = list(colors[i % len(colors)])

    for sensor, site in zip(RANGE_SENSORS, names.CAR_RANGE_SITES):
        spec.add_sensor(
            name=sensor,
            type=mujoco.mjtSensor.mjSENS_RANGEFINDER,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=names.car_name(0, site),
            # Data spec, a bit mask of mjtRayDataField: distance only (one value per sensor).
            intprm=[1 << int(mujoco.mjtRayDataField.mjRAYDATA_DIST), 0, 0],
        )

    # Straight down, 60 deg field of view covering the arena and its walls.
    height = (h + 0.6) / np.tan(np.radians(30))
    camera = spec.worldbody.add_camera(name=OVERHEAD_CAMERA, pos=[0, 0, height], fovy=60)
    camera.quat = [1, 0, 0, 0]
    return spec


def build_arena_model(config: ObstacleAvoidConfig) -> mujoco.MjModel:
    """Compile the arena (the suite's scene builder for kind `obstacle_avoid`)."""
    return build_arena_spec(config).compile()


# ----- pure core -----------------------------------------------------------------
def advance_obstacles(pos: np.ndarray, vel: np.ndarray, radii: np.ndarray, half_m: float, dt_s: float):
    """Move obstacles (n, 2) for `dt_s` at velocities (n, 2) m/s, bouncing off walls at +-half_m.

    A bounce mirrors the position about the wall and flips that velocity
    component, so an obstacle never ends a step inside a wall. Returns new
    (pos, vel) arrays.
    """
    pos = pos + vel * dt_s
    vel = vel.copy()
    limit = half_m - radii[:, None]  # (n, 1): the centre's reach
    over = pos > limit
    under = pos < -limit
    pos = np.where(over, 2 * limit - pos, pos)
    pos = np.where(under, -2 * limit - pos, pos)
    vel = np.where(over, -np.abs(vel), vel)
    vel = np.where(under, np.abs(vel), vel)
    return pos, vel


def sample_clear_points(rng, radii, half_m: float, keep_out, clearance_m: float, tries: int = 500) -> np.ndarray:
    """Centres (n, 2) for discs of `radii` inside +-half_m, clear of `keep_out` and each other.

    keep_out: list of (x, y, radius); every gap (surface to surface) is at least
    `clearance_m` where possible; after `tries` draws a point only clears the walls.
    """
    placed = list(keep_out)
    points = []
    for radius in radii:
        reach = half_m - radius - 0.05
        for _ in range(tries):
            p = rng.uniform(-reach, reach, size=2)
            if all(np.hypot(p[0] - x, p[1] - y) >= radius + r + clearance_m for x, y, r in placed):
                break
        points.append(p)
        placed.append((p[0], p[1], radius))
    return np.array(points, dtype=float).reshape(len(radii), 2)


def rangefinder_metres(raw: np.ndarray, hit_heights_m: np.ndarray, max_m: float) -> np.ndarray:
    """Sensor readings (m): MuJoCo's -1 (miss), floor hits and far hits all read `max_m`."""
    raw = np.asarray(raw, dtype=float)
    miss = (raw < 0) | (hit_heights_m < FLOOR_HIT_HEIGHT_M)
    return np.where(miss, max_m, np.minimum(raw, max_m))


def beam_directions(axis: np.ndarray, up: np.ndarray, beam_deg: float, n_rays: int) -> np.ndarray:
    """(n_rays, 3) unit directions fanned evenly over `beam_deg` about `up`, centred on `axis`.

    Rodrigues' rotation of the sensor's axis about the car's up axis: rays stay at the
    axis's height above the floor when the car is level (the fan is horizontal).
    """
    axis, up = np.asarray(axis, float), np.asarray(up, float)
    angles = np.radians(np.linspace(-beam_deg / 2, beam_deg / 2, n_rays))[:, None]
    cross, along = np.cross(up, axis), up * np.dot(up, axis)
    return axis * np.cos(angles) + cross * np.sin(angles) + along * (1 - np.cos(angles))


def wander_steering(x, y, yaw, previous, kick, half_m: float, lookahead_m: float = 2.0, margin_m: float = 1.2):
    """car1's steering in [-1, 1]: a random walk, overridden by a full turn to the centre near a wall.

    previous: last steering; kick: this step's random increment. When the point
    `lookahead_m` ahead leaves the box inset by `margin_m`, steer at full lock
    towards the arena centre.
    """
    ax, ay = x + lookahead_m * np.cos(yaw), y + lookahead_m * np.sin(yaw)
    inner = half_m - margin_m
    if abs(ax) > inner or abs(ay) > inner:
        to_centre = wrap_angle(np.arctan2(-y, -x) - yaw)
        return 1.0 if to_centre >= 0 else -1.0
    return float(np.clip(0.8 * previous + kick, -1.0, 1.0))


class WanderDriver:
    """Scripted driver of car1: constant throttle, random-walk steering, turns away from walls."""

    def __init__(self, half_m: float, throttle: float, steer_noise: float):
        self.half_m, self.throttle, self.steer_noise = half_m, throttle, steer_noise
        self._rng = np.random.default_rng(0)
        self._steering = 0.0

    def reset(self, rng: np.random.Generator) -> None:
        self._rng, self._steering = rng, 0.0

    def act(self, ego: CarState, others, time_s: float):
        kick = self.steer_noise * self._rng.standard_normal()
        self._steering = wander_steering(ego.x_m, ego.y_m, ego.yaw_rad, self._steering, kick, self.half_m)
        return clean_output(self._steering, self.throttle, mode="lap", phase="wander", gate=False)


def arena_state(physics: RCPhysics, index: int) -> CarState:
    """Car `index`'s world-frame state; the track-frame fields are 0 (the arena has no track)."""
    h = physics.fleet.handles[index]
    x, y, yaw = car_pose(physics.data.ptr, h)
    return CarState(
        index=index,
        x_m=x,
        y_m=y,
        yaw_rad=yaw,
        speed_mps=car_forward_speed(physics.data.ptr, h),
        yaw_rate_rad_s=float(physics.data.qvel[h.qvel_adr + 5]),
        s_m=0.0,
        lateral_m=0.0,
        heading_error_rad=0.0,
        curvature_1pm=0.0,
    )


# ----- task ----------------------------------------------------------------------
class ObstacleAvoid(RCTask):
    """Drive in the arena without touching walls, obstacles or car1 (see module docstring)."""

    def __init__(self, config: ObstacleAvoidConfig, random=None):
        super().__init__(config.common, n_cars=config.n_cars, random=random)
        self.config = config
        self.radii = config.radii()
        self.obstacle_pos = np.zeros((config.n_obstacles, 2))  # m, world frame
        self.obstacle_vel = np.zeros((config.n_obstacles, 2))  # m/s
        self.crash_count = 0
        self.in_contact = False
        self.odometer_m = 0.0  # unsigned path length
        self._last_xy = np.zeros(2)
        self._anchor_xy = np.zeros(2)
        self._anchor_t = 0.0
        self._ids: dict[str, np.ndarray] | None = None

    def _lookup(self, physics: RCPhysics) -> None:
        m = physics.model.ptr
        bodies = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, OBSTACLE_BODY.format(i)) for i in range(len(self.radii))
        ]
        sensors = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, s) for s in RANGE_SENSORS]
        self._ids = {
            "mocap": np.array([m.body_mocapid[b] for b in bodies], dtype=int),
            "sensor_adr": np.array([m.sensor_adr[s] for s in sensors], dtype=int),
            "sites": np.array([m.sensor_objid[s] for s in sensors], dtype=int),
        }

    # ----- episode start -----------------------------------------------------------
    def place_cars(self, physics: RCPhysics) -> None:
        if self._ids is None:
            self._lookup(physics)
        c, rng = self.config, self.random
        reach = c.half_m - c.start_margin_m
        x, y = rng.uniform(-reach, reach, size=2)
        yaw = rng.uniform(-np.pi, np.pi)
        set_car_pose(physics.model.ptr, physics.data.ptr, 0, x, y, yaw, c.start_speed_mps)
        # The ego's keep-out disc covers the car (0.3 m) so spawns keep the clearance to its corners.
        keep_out = [(x, y, 0.3)]
        if c.other_car:
            ((ox, oy),) = sample_clear_points(rng, [0.3], c.half_m - 0.5, keep_out, c.spawn_clearance_m)
            set_car_pose(physics.model.ptr, physics.data.ptr, 1, ox, oy, rng.uniform(-np.pi, np.pi), 0.0)
            keep_out.append((ox, oy, 0.3))
        self.obstacle_pos = sample_clear_points(rng, self.radii, c.half_m, keep_out, c.spawn_clearance_m)
        speeds = rng.uniform(*c.obstacle_speed_mps, size=len(self.radii))
        headings = rng.uniform(-np.pi, np.pi, size=len(self.radii))
        self.obstacle_vel = np.stack([speeds * np.cos(headings), speeds * np.sin(headings)], axis=1)
        self._write_obstacles(physics)
        self._last_xy = self._anchor_xy = np.array([x, y])
        self._anchor_t = 0.0
        self.crash_count, self.in_contact, self.odometer_m, self._onset = 0, False, 0.0, False

    def scripted_drivers(self, physics: RCPhysics) -> dict:
        if not self.config.other_car:
            return {}
        c = self.config
        return {1: WanderDriver(c.half_m, c.other_throttle, c.other_steer_noise)}

    def _write_obstacles(self, physics: RCPhysics) -> None:
        if len(self.radii):
            assert self._ids is not None  # looked up by place_cars
            physics.data.mocap_pos[self._ids["mocap"], :2] = self.obstacle_pos

    # ----- stepping hooks ----------------------------------------------------------
    def car_states(self, physics: RCPhysics) -> list[CarState]:
        # World-frame states: the projection onto a circuit (~1 ms a car) means nothing here.
        return [arena_state(physics, i) for i in range(self.n_cars)]

    def driver_states(self, physics: RCPhysics, states: list[CarState]) -> list[CarState]:
        # car1 wanders at random: nothing to compensate, and no track to project onto.
        return states

    def before_physics(self, physics: RCPhysics) -> None:
        # Kinematic obstacles: jump to where they will be at the end of this control step.
        self.obstacle_pos, self.obstacle_vel = advance_obstacles(
            self.obstacle_pos, self.obstacle_vel, self.radii, self.config.half_m, CONTROL_TIMESTEP_S
        )
        self._write_obstacles(physics)

    def progress_delta(self, physics: RCPhysics, states: list[CarState]) -> list[float]:
        """The ego's forward displacement this step (m, signed: reversing subtracts); 0 for car1."""
        ego = states[0]
        xy = np.array([ego.x_m, ego.y_m])
        step = xy - self._last_xy
        self._last_xy = xy
        self.odometer_m += float(np.hypot(*step))
        delta = [0.0] * self.n_cars
        delta[0] = float(step @ [np.cos(ego.yaw_rad), np.sin(ego.yaw_rad)])
        return delta

    def after_physics(self, physics: RCPhysics, states: list[CarState], contacts) -> None:
        touching = any(0 in pair for pair in contacts)
        self._onset = touching and not self.in_contact
        self.in_contact = touching
        self.crash_count += int(self._onset)
        xy = np.array([states[0].x_m, states[0].y_m])
        if np.hypot(*(xy - self._anchor_xy)) > self.config.immobilized_radius_m:
            self._anchor_xy, self._anchor_t = xy, physics.data.time

    def check_failure(self, physics: RCPhysics, states: list[CarState]) -> str | None:
        c = self.config
        if self.in_contact and c.end_on_crash:
            return "crashed"
        if physics.data.time - self._anchor_t >= c.immobilized_after_s - 0.5 * CONTROL_TIMESTEP_S:
            return "immobilized"
        return None

    def zero_reward_terms(self) -> dict[str, float]:
        return {"distance": 0.0, "survival": 0.0, "crash": 0.0}

    def domain_reward_terms(self, physics, states, agent, delta_m, contacts) -> dict[str, float]:
        c = self.config
        return {
            "distance": c.distance_per_m * delta_m,
            "survival": 0.0 if self.in_contact else c.survival_bonus,
            "crash": -c.crash_penalty if self._onset else 0.0,
        }

    # ----- observations ------------------------------------------------------------
    def rangefinder(self, physics: RCPhysics, noise: bool = True) -> np.ndarray:
        """The three ray lengths (m): left, centre, right, in [0, rangefinder_max_m]."""
        if self._ids is None:
            self._lookup(physics)
        assert self._ids is not None
        d = physics.data
        sites = self._ids["sites"]
        if self.config.rangefinder_beam_deg > 0:
            out = self._beam_readings(physics)
        else:
            raw = d.sensordata[self._ids["sensor_adr"]]
            # Hit height = site height + length * z component of the ray (the site's z axis).
            heights = d.site_xpos[sites, 2] + np.maximum(raw, 0) * d.site_xmat[sites, 8]
            out = rangefinder_metres(raw, heights, self.config.rangefinder_max_m)
        if noise and self.config.rangefinder_noise_m > 0:
            out = out + self.config.rangefinder_noise_m * self.random.standard_normal(3)
            out = np.clip(out, 0.0, self.config.rangefinder_max_m)
        return out

    def _beam_readings(self, physics: RCPhysics) -> np.ndarray:
        """Each sensor's nearest hit over its beam's fan of rays (m), as `rangefinder_metres` reads one ray."""
        assert self._ids is not None
        m, d, c = physics.model.ptr, physics.data.ptr, self.config
        n = c.rangefinder_beam_rays
        geom = np.zeros(n, dtype=np.int32)
        dist = np.zeros(n)
        out = np.empty(len(self._ids["sites"]))
        for k, site in enumerate(self._ids["sites"]):
            body = int(m.site_bodyid[site])
            xmat = d.site_xmat[site].reshape(3, 3)
            dirs = beam_directions(xmat[:, 2], d.xmat[body].reshape(3, 3)[:, 2], c.rangefinder_beam_deg, n)
            origin = d.site_xpos[site]
            # Same exclusion as MuJoCo's rangefinder: the body the sensor sits on.
            mujoco.mj_multiRay(m, d, origin, dirs.reshape(-1), None, 1, body, geom, dist, None, n, c.rangefinder_max_m)
            heights = origin[2] + np.maximum(dist, 0) * dirs[:, 2]
            out[k] = rangefinder_metres(dist, heights, c.rangefinder_max_m).min()
        return out

    def domain_observations(self, physics: RCPhysics, agent: int, states: list[CarState]) -> dict[str, np.ndarray]:
        obs = collections.OrderedDict()
        if self.n_cars > 1:
            ego, other = states[0], states[1]
            dx, dy = other.x_m - ego.x_m, other.y_m - ego.y_m
            cos, sin = np.cos(ego.yaw_rad), np.sin(ego.yaw_rad)
            rel_yaw = float(wrap_angle(other.yaw_rad - ego.yaw_rad))
            obs["others_ego_frame"] = np.array([[cos * dx + sin * dy, -sin * dx + cos * dy, other.speed_mps, rel_yaw]])
        obs["rangefinder"] = self.rangefinder(physics)
        return obs

    def domain_observation_specs(self, physics: RCPhysics) -> dict[str, specs.Array]:
        spec = collections.OrderedDict()
        if self.n_cars > 1:
            spec["others_ego_frame"] = specs.Array((1, 4), np.float64, name="others_ego_frame")
        spec["rangefinder"] = specs.BoundedArray(
            (3,), np.float64, 0.0, self.config.rangefinder_max_m, name="rangefinder"
        )
        return spec


OBSTACLE_AVOID = TaskKind(ObstacleAvoidConfig, ObstacleAvoid, build_arena_model)

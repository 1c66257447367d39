"""Every MJCF name that Python code refers to, in one place."""

CAR_MODEL_FILE = "rc_car/rc_car.xml"
CAR_BODY = "chassis"
CAR_ROOT_JOINT = "root"
CAR_PAINT_MATERIAL = "body_paint"
CAR_FISHEYE_CAMERA = "fisheye"
CAR_CHASE_CAMERA = "chase"
CAR_COLLISION_GEOM = "chassis_collision"
CAR_IMU_SITE = "imu"
CAR_RANGE_SITES = ("range_left", "range_center", "range_right")
CAR_STEER_JOINTS = ("front_left_steer", "front_right_steer")
CAR_SPIN_JOINTS = ("front_left_spin", "front_right_spin", "rear_left_spin", "rear_right_spin")
# Order matters: commands.command_to_ctrl returns controls in this order.
CAR_ACTUATORS = (
    "steer_left",
    "steer_right",
    "drive_front_left",
    "drive_front_right",
    "drive_rear_left",
    "drive_rear_right",
)

FLOOR_GEOM = "floor"
HOME_KEY = "home"


def car_prefix(index: int) -> str:
    """Name prefix of car `index` in a scene: 'car0/', 'car1/', ..."""
    return f"car{index}/"


def car_name(index: int, element: str) -> str:
    """Full scene name of one of car `index`'s elements."""
    return car_prefix(index) + element

"""A privileged reference for the obstacle task: what the same action set scores when it sees everything.

The DQN agent and the hand rule see three rays; this planner reads the arena's true
state (every obstacle's position and velocity, car1's pose and speed) and, at every
control step, picks the first action of the candidate plan that keeps the largest
clearance over the next `horizon_s`. It is a reference, not a rival: the gap between
it and a ray-driven policy is what the sensors hide (a 0.2 m post slips between rays
45 deg apart), so it bounds how far learning from the rays can go with these actions.

Prediction is deliberately simple and pure (`predict_obstacles`, `bicycle_rollouts`,
`plan_clearances`): obstacles glide and bounce exactly as `arena.advance_obstacles`
moves them, car1 keeps its heading and speed (its random-walk steering cannot be
known), and the ego follows a kinematic bicycle whose speed relaxes to each action's
cruise speed. A plan holds one action for a while, then another.
"""

from __future__ import annotations

import itertools

import numpy as np

from rc_testbed.dqn.actions import LEFT, N_ACTIONS, REVERSE, RIGHT, STRAIGHT, ActionConfig
from rc_testbed.suite.arena import advance_obstacles
from rc_testbed.suite.base import CONTROL_TIMESTEP_S

CAR_RADIUS_M = 0.25  # a disc holding the 1/8 car's footprint about its centre, as the planner sees it
CLEARANCE_CAP_M = 0.6  # clearances beyond this are all "safe": among safe plans, the faster one wins
SPEED_WEIGHT = 0.05  # score per (m/s x step) of forward speed, against 10 per metre of clearance
HOLDS = (3, 10, 20)  # steps the first action is held before the plan's second action


def candidate_plans(steps: int) -> np.ndarray:
    """(P, steps) action sequences: each first action held for each of HOLDS, then each forward action."""
    plans = []
    for first, hold, second in itertools.product(range(N_ACTIONS), HOLDS, (LEFT, STRAIGHT, RIGHT)):
        hold = min(hold, steps)
        plans.append([first] * hold + [second] * (steps - hold))
    return np.array(plans, dtype=np.int64)


def predict_obstacles(pos: np.ndarray, vel: np.ndarray, radii: np.ndarray, half_m: float, steps: int) -> np.ndarray:
    """(steps, n, 2) obstacle centres after each of the next `steps` control steps (the arena's own motion)."""
    out = np.zeros((steps, len(pos), 2))
    for k in range(steps):
        pos, vel = advance_obstacles(pos, vel, radii, half_m, CONTROL_TIMESTEP_S)
        out[k] = pos
    return out


def bicycle_rollouts(
    x: float,
    y: float,
    yaw: float,
    speed: float,
    plans: np.ndarray,
    steer_rad: np.ndarray,
    cruise_mps: np.ndarray,
    wheelbase_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Every plan's (P, steps, 2) ego centres and (P, steps) speeds.

    steer_rad and cruise_mps (n_actions,) are each action's bicycle angle and the speed it
    settles at; speed moves towards it by at most 4 m/s^2 up and 8 m/s^2 down (brakes bite harder).
    """
    n_plans, steps = plans.shape
    px, py, heading = np.full(n_plans, x), np.full(n_plans, y), np.full(n_plans, yaw)
    v = np.full(n_plans, speed)
    xy = np.zeros((n_plans, steps, 2))
    speeds = np.zeros((n_plans, steps))
    dt = CONTROL_TIMESTEP_S
    for k in range(steps):
        action = plans[:, k]
        v = v + np.clip(cruise_mps[action] - v, -8.0 * dt, 4.0 * dt)
        heading = heading + v / wheelbase_m * np.tan(steer_rad[action]) * dt
        px, py = px + v * np.cos(heading) * dt, py + v * np.sin(heading) * dt
        xy[:, k, 0], xy[:, k, 1], speeds[:, k] = px, py, v
    return xy, speeds


def plan_clearances(
    ego_xy: np.ndarray, obstacles: np.ndarray, radii: np.ndarray, car_xy: np.ndarray | None, half_m: float
) -> np.ndarray:
    """(P,) each plan's smallest gap (m) over its steps to an obstacle, car1 or a wall (negative: contact).

    ego_xy (P, steps, 2); obstacles (steps, n, 2) with radii (n,); car_xy (steps, 2) or None.
    """
    gaps = half_m - np.abs(ego_xy).max(axis=2) - CAR_RADIUS_M  # walls: (P, steps)
    if len(radii):
        to_obstacles = np.linalg.norm(ego_xy[:, :, None] - obstacles[None], axis=3) - radii - CAR_RADIUS_M
        gaps = np.minimum(gaps, to_obstacles.min(axis=2))
    if car_xy is not None:
        gaps = np.minimum(gaps, np.linalg.norm(ego_xy - car_xy[None], axis=2) - 2 * CAR_RADIUS_M)
    clearance: np.ndarray = gaps.min(axis=1)
    return clearance


class PrivilegedPlanner:
    """Policy with the arena's true state: `bind(env)` once per environment, then call with any state.

    `run_episode` binds it; its actions are those of `actions`, as the rule's and the agent's.
    """

    privileged = True

    def __init__(self, actions: ActionConfig = ActionConfig(), horizon_s: float = 1.6):
        self.actions = actions
        self.steps = max(1, round(horizon_s / CONTROL_TIMESTEP_S))
        self.plans = candidate_plans(self.steps)
        self._env = None

    def bind(self, env) -> None:
        self._env = env

    def __call__(self, state) -> int:
        if self._env is None:
            raise RuntimeError("PrivilegedPlanner needs the environment: call bind(env) before acting")
        task, physics = self._env.task, self._env.physics
        drive = physics.fleet.drive[0]
        top_mps = drive.max_wheel_speed_rad_s * drive.wheel_radius_m * drive.motor_gain
        a = self.actions
        steer = np.zeros(N_ACTIONS)
        steer[LEFT], steer[RIGHT] = a.steer * drive.max_steer_rad, -a.steer * drive.max_steer_rad
        cruise = np.full(N_ACTIONS, a.forward_throttle * top_mps)
        cruise[REVERSE] = a.reverse_throttle * top_mps * drive.reverse_fraction
        states = task.car_states(physics)
        ego = states[0]
        xy, speeds = bicycle_rollouts(
            ego.x_m, ego.y_m, ego.yaw_rad, ego.speed_mps, self.plans, steer, cruise, drive.wheelbase_m
        )
        half_m = task.config.half_m
        obstacles = predict_obstacles(task.obstacle_pos, task.obstacle_vel, task.radii, half_m, self.steps)
        car_xy = None
        if len(states) > 1:
            other = states[1]
            k = np.arange(1, self.steps + 1)[:, None] * CONTROL_TIMESTEP_S
            car_xy = np.array([other.x_m, other.y_m]) + other.speed_mps * k * [
                np.cos(other.yaw_rad),
                np.sin(other.yaw_rad),
            ]
        clearance = np.minimum(plan_clearances(xy, obstacles, task.radii, car_xy, half_m), CLEARANCE_CAP_M)
        score = 10.0 * clearance + SPEED_WEIGHT * speeds.sum(axis=1)
        return int(self.plans[int(np.argmax(score)), 0])

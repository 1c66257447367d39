"""The privileged reference planner: its predictions match the arena, and it uses what it sees."""

from __future__ import annotations

import numpy as np
import pytest

from rc_testbed.dqn.actions import LEFT, STRAIGHT
from rc_testbed.dqn.env import make_env, run_episode
from rc_testbed.dqn.privileged import (
    CAR_RADIUS_M,
    PrivilegedPlanner,
    bicycle_rollouts,
    candidate_plans,
    plan_clearances,
    predict_obstacles,
)
from rc_testbed.suite.base import CONTROL_TIMESTEP_S


def test_predicted_obstacles_are_where_the_arena_moves_them():
    env = make_env(3, {"other_car": False})
    env.reset()
    task = env.task
    predicted = predict_obstacles(task.obstacle_pos, task.obstacle_vel, task.radii, task.config.half_m, 30)
    for k in range(30):
        env.step(np.array([0.0, 0.0]))
        np.testing.assert_allclose(task.obstacle_pos, predicted[k], atol=1e-9)
    env.close()


def test_bicycle_rollouts_drive_lines_and_circles():
    plans = np.array([[STRAIGHT] * 50, [LEFT] * 50])
    steer = np.array([0.3, 0.0, -0.3, 0.0])
    cruise = np.full(4, 2.0)
    xy, speeds = bicycle_rollouts(1.0, -2.0, 0.0, 2.0, plans, steer, cruise, wheelbase_m=0.33)
    assert np.all(speeds == 2.0)
    np.testing.assert_allclose(xy[0, -1], [1.0 + 2.0 * 50 * CONTROL_TIMESTEP_S, -2.0])
    # Full lock: every step turns the heading by the same angle and advances v dt, so the points lie
    # on one circle, of the bicycle's radius L / tan(steer) (to the chord's tiny difference).
    a, b, c = xy[1, 0], xy[1, 12], xy[1, 30]
    sides = [np.linalg.norm(b - c), np.linalg.norm(a - c), np.linalg.norm(a - b)]
    area = 0.5 * abs((b - a)[0] * (c - a)[1] - (b - a)[1] * (c - a)[0])
    circumradius = np.prod(sides) / (4 * area)
    assert circumradius == pytest.approx(0.33 / np.tan(0.3), rel=0.01)
    assert xy[1, 5, 1] > -2.0  # and it turns left
    slowing = bicycle_rollouts(0.0, 0.0, 0.0, 2.0, plans[:1], steer, np.zeros(4), 0.33)[1][0]
    np.testing.assert_allclose(slowing[:3], [2.0 - 0.32, 2.0 - 0.64, 2.0 - 0.96])  # brakes at 8 m/s^2


def test_plan_clearances_match_brute_force():
    rng = np.random.default_rng(0)
    ego = rng.uniform(-4, 4, (6, 10, 2))
    obstacles = rng.uniform(-5, 5, (10, 3, 2))
    radii = np.array([0.2, 0.35, 0.5])
    car = rng.uniform(-5, 5, (10, 2))
    got = plan_clearances(ego, obstacles, radii, car, half_m=6.0)
    for p in range(6):
        gaps = []
        for k in range(10):
            x, y = ego[p, k]
            gaps.append(6.0 - max(abs(x), abs(y)) - CAR_RADIUS_M)
            gaps += [np.hypot(*(ego[p, k] - obstacles[k, i])) - radii[i] - CAR_RADIUS_M for i in range(3)]
            gaps.append(np.hypot(*(ego[p, k] - car[k])) - 2 * CAR_RADIUS_M)
        assert got[p] == pytest.approx(min(gaps))


def test_candidate_plans_start_with_every_action():
    plans = candidate_plans(40)
    assert plans.shape == (36, 40) and set(plans[:, 0]) == {0, 1, 2, 3}


def test_the_planner_keeps_off_the_walls_where_driving_straight_does_not():
    task = {"n_obstacles": 0, "other_car": False, "time_limit_s": 8.0, "end_on_crash": True}
    env = make_env(0, task)
    straight = run_episode(env, lambda state: STRAIGHT, 11)
    planned = run_episode(env, PrivilegedPlanner(), 11)
    env.close()
    assert straight.status == "crashed"  # 8 s at 2.3 m/s is past any wall of the 12 m arena
    assert planned.status == "time_up" and planned.distance_m > 12.0


def test_an_unbound_planner_says_what_it_needs():
    with pytest.raises(RuntimeError, match="bind"):
        PrivilegedPlanner()(np.zeros(4))


def test_compare_adds_the_privileged_row_on_the_same_episodes(tmp_path, capsys):
    import json

    from rc_testbed.cli import main

    out = tmp_path / "c.json"
    argv = ["dqn", "compare", "--privileged", "--episodes", "2", "--time-limit", "2", "--json", str(out)]
    assert main(argv) == 0
    results = json.loads(out.read_text())
    assert set(results) >= {"rule", "random", "privileged"}
    assert len(results["privileged"]["episodes"][0]["distance_m"]) == 2
    assert results["privileged"]["runs"] == ["privileged planner (true obstacle states)"]
    assert "| privileged |" in capsys.readouterr().out

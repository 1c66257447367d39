"""The vehicle interface (world/interface.py) against hand-computed references, alone and in the tasks."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from rc_testbed import suite
from rc_testbed.world.commands import DriveTrainConfig, ackermann_angles
from rc_testbed.world.interface import (
    IDEAL,
    PAPER,
    InterfaceProfile,
    draw_delay_s,
    esc_output,
    get_profile,
    next_pulse_s,
    ramp_steps,
)
from rc_testbed.world.scene import pose_on_track, set_car_pose

DT = 0.002
# A chain with one fixed delay and nothing random: arrival times can be computed by hand.
FIXED_30MS = dataclasses.replace(IDEAL, name="fixed", transport_s=0.03)


def test_paper_profile_mean_delay_is_the_sum_of_its_parts():
    p = PAPER
    expected = p.readout_s + 0.5 / p.camera_fps + p.compute_s + p.transport_s + 0.5 / p.pwm_hz
    assert p.mean_delay_s() == pytest.approx(expected)
    assert 0.03 < p.mean_delay_s() < 0.05  # tens of milliseconds, as on the car
    assert IDEAL.mean_delay_s() == 0.0


@pytest.mark.parametrize("total_ms", [0, 20, 40, 100])
def test_with_mean_delay_sets_the_mean_and_keeps_the_actuators(total_ms):
    p = PAPER.with_mean_delay(total_ms / 1000)
    assert p.mean_delay_s() == pytest.approx(total_ms / 1000)
    assert p.servo_slew_rad_s == PAPER.servo_slew_rad_s and p.esc_double_tap_reverse
    # The sampled delays average to the mean (PWM wait included, over random phases).
    rng = np.random.default_rng(0)
    waits = []
    for _ in range(4000):
        ready = draw_delay_s(p, rng)
        phase = rng.uniform(0, p.pwm_period_s) if p.pwm_hz else 0.0
        waits.append(next_pulse_s(ready, phase, p.pwm_period_s))
    assert np.mean(waits) == pytest.approx(total_ms / 1000, abs=0.0015)


def test_next_pulse_is_the_first_pulse_at_or_after_ready():
    assert next_pulse_s(0.031, 0.005, 0.02) == pytest.approx(0.045)
    assert next_pulse_s(0.045, 0.005, 0.02) == pytest.approx(0.045)
    assert next_pulse_s(0.0451, 0.005, 0.02) == pytest.approx(0.065)
    assert next_pulse_s(0.0123, 0.0, 0.0) == 0.0123


def test_frame_age_and_compute_jitter_stay_in_their_ranges():
    rng = np.random.default_rng(1)
    p = PAPER
    d = np.array([draw_delay_s(p, rng) for _ in range(2000)])
    low = p.readout_s + p.compute_s - p.compute_jitter_s + p.transport_s
    assert d.min() >= low and d.max() <= low + 1 / p.camera_fps + 2 * p.compute_jitter_s
    assert d.std() > 0.002  # it jitters


def test_delay_draws_are_numpys_uniform_draws_bit_for_bit():
    # The draws are made with `random()`, scaled as `uniform` scales them: the same delays as before.
    mine, theirs = np.random.default_rng(7), np.random.default_rng(7)
    for _ in range(500):
        age = PAPER.readout_s + theirs.uniform(0.0, PAPER.frame_period_s)
        jitter = theirs.uniform(-1.0, 1.0) * PAPER.compute_jitter_s
        assert draw_delay_s(PAPER, mine) == age + PAPER.compute_s + jitter + PAPER.transport_s


def test_esc_needs_neutral_between_brake_and_reverse():
    state = "forward"
    out, state = esc_output(0.5, state, 0.05, True)
    assert (out, state) == (0.5, "forward")
    out, state = esc_output(-0.8, state, 0.05, True)
    assert (out, state) == (0.0, "brake")  # brakes, never reverses straight from forward
    out, state = esc_output(-0.8, state, 0.05, True)
    assert (out, state) == (0.0, "brake")  # holding the stick back keeps braking
    out, state = esc_output(0.0, state, 0.05, True)
    assert (out, state) == (0.0, "armed")
    out, state = esc_output(-0.8, state, 0.05, True)
    assert (out, state) == (-0.8, "reverse")
    out, state = esc_output(0.3, state, 0.05, True)
    assert (out, state) == (0.3, "forward")
    assert esc_output(-0.8, "forward", 0.05, False) == (-0.8, "forward")  # the ideal ESC reverses at once


def test_ramp_steps_round_the_slew_time_up_to_whole_steps():
    assert ramp_steps(0.0, 0.1, 5.0, DT) == 10
    assert ramp_steps(0.0, 0.101, 5.0, DT) == 11
    assert ramp_steps(0.2, 0.2, 5.0, DT) == 1
    assert ramp_steps(0.0, 0.3, math.inf, DT) == 0


def test_profiles_by_name_dict_and_override():
    assert get_profile("ideal") is IDEAL
    p = get_profile({"base": "paper", "compute_s": 0.02})
    assert p.compute_s == 0.02 and p.pwm_hz == PAPER.pwm_hz
    assert get_profile("paper", 0.08).mean_delay_s() == pytest.approx(0.08)
    with pytest.raises(ValueError, match="profiles are"):
        get_profile("fast")
    with pytest.raises(ValueError, match="valid"):
        get_profile({"base": "paper", "delay": 1})
    with pytest.raises(ValueError, match="compute_s"):
        InterfaceProfile(compute_s=-1.0)


# ----- in the tasks -----------------------------------------------------------------------
def _steer_act(physics, car=0):
    return physics.data.act[physics.fleet.handles[car].steer_act_adr[0]]


def _time_steering_arrives(domain, task, interface, command=(1.0, 0.0), steps=100):
    env = suite.load(domain, task, task_kwargs={"random": 0, "interface": interface})
    env.reset()
    physics = env.physics
    t0 = physics.data.time
    start = _steer_act(physics)
    env.task.before_step(np.array(command), physics)
    for _ in range(steps):
        physics.step(1)
        if abs(_steer_act(physics) - start) > 1e-6:
            # The set-point moved during the step just taken: the command acted at its start.
            return physics.data.time - DT - t0, env
    return None, env


@pytest.mark.parametrize("domain, task", [("track", "lane_keep"), ("arena", "obstacle_avoid")])
def test_a_step_command_arrives_exactly_when_the_delay_says(domain, task):
    arrived, _ = _time_steering_arrives(domain, task, FIXED_30MS)
    assert arrived == pytest.approx(0.030, abs=1e-9)
    arrived, _ = _time_steering_arrives(domain, task, "ideal")
    assert arrived == pytest.approx(0.0, abs=1e-9)


def test_the_pwm_train_quantises_the_arrival_to_a_pulse():
    profile = dataclasses.replace(FIXED_30MS, pwm_hz=50.0)
    arrived, env = _time_steering_arrives("track", "lane_keep", profile)
    phase = env.physics.interfaces[0].pwm_phase_s
    expected = next_pulse_s(0.03, phase, 0.02)
    # On the 2 ms physics grid: the first step starting at or after the pulse.
    assert arrived == pytest.approx(math.ceil(expected / DT - 1e-9) * DT, abs=1e-9)


def test_slew_limited_steering_ramps_at_the_set_rate():
    slew = 4.0  # rad/s of the virtual angle
    profile = dataclasses.replace(IDEAL, name="slow_servo", servo_slew_rad_s=slew)
    env = suite.load("track", "lane_keep", task_kwargs={"random": 0, "interface": profile})
    env.reset()
    physics = env.physics
    drive = DriveTrainConfig()
    env.task.before_step(np.array([1.0, 0.0]), physics)
    target_left, _ = ackermann_angles(drive.max_steer_rad, drive.wheelbase_m, drive.track_width_m)
    setpoints = []
    for _ in range(60):
        physics.step(1)
        setpoints.append(_steer_act(physics))
    steps = ramp_steps(0.0, drive.max_steer_rad, slew, DT)  # 0.38 rad at 4 rad/s: 95 ms = 48 steps
    assert steps == 48
    ramp = np.array(setpoints[:steps])
    # Linear: equal increments, reaching the target at the last step and staying there.
    np.testing.assert_allclose(np.diff(ramp), target_left / steps, rtol=1e-9)
    assert setpoints[steps - 1] == pytest.approx(target_left)
    np.testing.assert_allclose(setpoints[steps:], target_left)
    # The virtual angle's rate is the set one, within one physics step of rounding.
    assert drive.max_steer_rad / (steps * DT) == pytest.approx(slew, rel=DT * slew / drive.max_steer_rad + 1e-9)


def _speed_after(commands, interface="paper", start_speed=0.0):
    env = suite.load(
        "track",
        "lane_keep",
        task_kwargs={"random": 0, "interface": interface, "start_speed_mps": start_speed, "start_s_m": 1.0},
    )
    ts = env.reset()
    for command in commands:
        ts = env.step(np.array(command))
    return float(ts.observation["speed"][0])


def test_reverse_needs_a_neutral_after_a_brake():
    # Driving, then the stick held back: the car brakes to a stop and stays there.
    assert _speed_after([(0, 0.5)] * 25 + [(0, -0.8)] * 60) > -0.05
    # The same, with the stick at neutral for two control steps first: it reverses.
    assert _speed_after([(0, 0.5)] * 25 + [(0, -0.8)] * 30 + [(0, 0)] * 2 + [(0, -0.8)] * 30) < -0.3
    # The ideal ESC reverses straight away.
    assert _speed_after([(0, 0.5)] * 25 + [(0, -0.8)] * 60, interface="ideal") < -0.3


def test_splitting_the_control_step_at_events_changes_no_trajectory(monkeypatch):
    def run(one_step_at_a_time):
        env = suite.load("track", "overtake_straight", task_kwargs={"random": 3})
        if one_step_at_a_time:
            # The contact watch's path: one physics step per call, every event checked each step.
            monkeypatch.setattr(env.physics.contact_watch, "in_reach", lambda *a: True)
        env.reset()
        rng = np.random.default_rng(0)
        for _ in range(40):
            env.step(rng.uniform(-1, 1, 2))
        return env.physics.data.qpos.copy()

    np.testing.assert_array_equal(run(False), run(True))


@pytest.mark.parametrize("integrator", ["model's", "RK4"])
@pytest.mark.parametrize("watched", [False, True])
def test_our_physics_step_is_dm_controls_own_step_bit_for_bit(monkeypatch, watched, integrator):
    """RCPhysics runs a control step as whole `mj_step`s between one `mj_step2` and one `mj_step1`
    (in chunks between events, or one physics step at a time near a car, reading every state's
    contacts); dm_control's legacy step, chunk by chunk or step by step, is the reference. With
    RK4, which dm_control steps whole, set before a reset as the physics reads it there."""
    from dm_control import mujoco as dm_mujoco

    from rc_testbed.suite.physics import RCPhysics

    def dm_control_chunks(self, nstep, dt):
        remaining = nstep
        while remaining:
            now = self.data.time
            next_event = self._apply_due(now)
            chunk = remaining
            if next_event != math.inf:
                chunk = min(remaining, max(1, math.ceil((next_event - now) / dt - 1e-6)))
            dm_mujoco.Physics._step_with_up_to_date_position_velocity(self, chunk)
            remaining -= chunk

    def dm_control_watched(self, nstep):
        for _ in range(nstep):
            self._apply_due(self.data.time)
            dm_mujoco.Physics._step_with_up_to_date_position_velocity(self, 1)
            self._touched.update(self.fleet.contacts(self.data.ptr))

    def run(reference):
        if reference:
            monkeypatch.setattr(RCPhysics, "_step_chunks", dm_control_chunks)
            monkeypatch.setattr(RCPhysics, "_step_watched", dm_control_watched)
        env = suite.load("track", "overtake_straight", task_kwargs={"random": 5, "randomization": True})
        if watched:
            monkeypatch.setattr(env.physics.contact_watch, "in_reach", lambda *a: True)
        if integrator == "RK4":
            env.physics.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        env.reset()
        # Car 0 starts against car 1's tail: contacts come and go inside the control steps.
        other = env.physics.car_states()[1]
        x, y, yaw = pose_on_track(env.physics.track, other.s_m - 0.5, other.lateral_m)
        set_car_pose(env.physics.model.ptr, env.physics.data.ptr, 0, x, y, yaw, 3.0)
        mujoco.mj_forward(env.physics.model.ptr, env.physics.data.ptr)
        rng = np.random.default_rng(1)
        seen = []
        physics = env.physics
        for _ in range(60):  # the task's step without its end at the crash: the cars keep pushing
            env.task.before_step(np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.3, 1.0)]), physics)
            physics.step(20)
            env.task.after_step(physics)
            d = physics.data
            seen.append((d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.xpos.copy(), physics.contacts()))
        monkeypatch.undo()
        return seen

    ours, theirs = run(False), run(True)
    touches = [bool(step[4]) for step in ours]
    assert 3 <= sum(touches) <= 57  # touches come and go
    for mine, reference in zip(ours, theirs):
        for a, b in zip(mine[:4], reference[:4]):
            np.testing.assert_array_equal(a, b)
        assert mine[4] == reference[4]


def test_every_task_defaults_to_the_paper_interface_for_every_car():
    for domain, task in suite.ALL_TASKS:
        env = suite.load(domain, task, task_kwargs={"random": 0})
        env.reset()
        assert env.task.common.interface.name == "paper", (domain, task)
        assert len(env.physics.interfaces) == env.physics.n_cars
        assert all(i.profile.mean_delay_s() > 0.03 for i in env.physics.interfaces)


def test_the_same_seed_gives_the_same_delays_and_trajectory():
    def run():
        env = suite.load("track", "overtake_corner", task_kwargs={"random": 11, "randomization": True})
        env.reset()
        for _ in range(30):
            env.step(np.array([0.2, 0.6]))
        return env.physics.data.qpos.copy(), env.physics.interfaces[0].pwm_phase_s

    (a, pa), (b, pb) = run(), run()
    np.testing.assert_array_equal(a, b)
    assert pa == pb


# ----- the expert's delay compensation (world/prediction.py) -------------------------------
def test_rollout_on_a_straight_and_on_a_circle_matches_the_analytic_pose():
    from rc_testbed.world.prediction import rollout_pose

    L = 0.33
    x, y, yaw, rate = rollout_pose(0.0, 0.0, 0.0, 5.0, 0.0, 0.0, [], 0.1, L, math.inf)
    assert (x, y, yaw, rate) == pytest.approx((0.5, 0.0, 0.0, 0.0))
    delta = 0.2  # constant: the rear axle runs on a circle of radius L / tan(delta)
    x, y, yaw, rate = rollout_pose(0.0, 0.0, 0.0, 4.0, delta, delta, [], 0.2, L, math.inf)
    w = 4.0 * math.tan(delta) / L
    assert yaw == pytest.approx(w * 0.2, rel=1e-9) and rate == pytest.approx(w)
    r = L / math.tan(delta)
    ax, ay = -L / 2, 0.0  # rear axle at the start
    ex = ax + r * math.sin(w * 0.2) + L / 2 * math.cos(w * 0.2)
    ey = ay + r * (1 - math.cos(w * 0.2)) + L / 2 * math.sin(w * 0.2)
    # Euler steps of 4 ms: within a few millimetres of the exact arc.
    assert math.hypot(x - ex, y - ey) < 0.01


def test_rollout_applies_in_flight_commands_at_their_time_and_slew():
    from rc_testbed.world.prediction import rollout_pose

    # Straight for 60 ms, then a command to 0.3 rad lands; the servo needs 60 ms to get there.
    _, _, yaw_late, _ = rollout_pose(0, 0, 0, 5.0, 0.0, 0.0, [(0.06, 0.3)], 0.1, 0.33, 5.0)
    _, _, yaw_none, _ = rollout_pose(0, 0, 0, 5.0, 0.0, 0.0, [], 0.1, 0.33, 5.0)
    _, _, yaw_early, _ = rollout_pose(0, 0, 0, 5.0, 0.0, 0.0, [(0.0, 0.3)], 0.1, 0.33, 5.0)
    assert yaw_none == 0.0 and 0 < yaw_late < yaw_early


def test_predicted_states_are_the_current_ones_without_delay_and_ahead_with_it():
    env = suite.load("track", "lane_keep", task_kwargs={"random": 0, "start_speed_mps": 4.0})
    env.reset()
    physics = env.physics
    states = physics.car_states()
    assert physics.predicted_states(states, 0.0) is states
    ahead = physics.predicted_states(states, physics.compensation_horizon_s)[0]
    assert physics.compensation_horizon_s == pytest.approx(PAPER.mean_delay_s())
    moved = math.hypot(ahead.x_m - states[0].x_m, ahead.y_m - states[0].y_m)
    assert moved == pytest.approx(4.0 * PAPER.mean_delay_s(), rel=0.05)


def test_profiles_survive_a_strict_json_round_trip():
    import json

    for profile in (PAPER, IDEAL):
        text = json.dumps(profile.to_dict(), allow_nan=False)
        assert get_profile(json.loads(text)) == profile

"""One contract over every registered task (after dm_control's suite test)."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rc_testbed import suite
from rc_testbed.suite import gym_adapter
from rc_testbed.world.commands import CommandError

TASKS = suite.ALL_TASKS
STEPS = 30


def rollout(domain, task, seed, steps=STEPS, **kwargs):
    env = suite.load(domain, task, task_kwargs={"random": seed, **kwargs})
    rng = np.random.default_rng(seed)
    timestep = env.reset()
    trace = [timestep]
    for _ in range(steps):
        if timestep.last():
            break
        timestep = env.step(rng.uniform(-1, 1, 2) * [0.3, 1.0])
        trace.append(timestep)
    env.close()
    return env, trace


def assert_matches_spec(observation, spec):
    assert list(observation) == list(spec)
    for name, value in observation.items():
        spec[name].validate(value)
        assert value.dtype == spec[name].dtype, name
        assert np.all(np.isfinite(value)), name


@pytest.mark.parametrize("domain,task", TASKS)
def test_observations_match_specs_and_rewards_are_finite(domain, task):
    env, trace = rollout(domain, task, seed=0)
    spec = env.observation_spec()
    for timestep in trace:
        assert_matches_spec(timestep.observation, spec)
        if timestep.reward is not None:
            assert np.isfinite(timestep.reward)
    assert env.task.status in suite.base.ALL_STATUSES
    # The reward is the sum of the terms the task reports.
    terms = env.task.reward_terms[0]
    assert terms and all(np.isfinite(v) for v in terms.values())
    assert trace[-1].reward == pytest.approx(sum(terms.values()))


@pytest.mark.parametrize("domain,task", TASKS)
def test_same_seed_same_trajectory_and_different_seeds_differ(domain, task):
    _, a = rollout(domain, task, seed=1)
    _, b = rollout(domain, task, seed=1)
    _, c = rollout(domain, task, seed=2)
    for ta, tb in zip(a, b):
        for name in ta.observation:
            np.testing.assert_array_equal(ta.observation[name], tb.observation[name])
    assert not np.allclose(a[0].observation["pose"], c[0].observation["pose"])


@pytest.mark.parametrize("domain,task", TASKS)
def test_observations_share_no_memory_between_steps(domain, task):
    _, trace = rollout(domain, task, seed=0, steps=3)
    first, second = trace[0].observation, trace[1].observation
    for name in first:
        assert not np.shares_memory(first[name], second[name]), name


@pytest.mark.parametrize("domain,task", TASKS)
def test_bad_actions_give_clear_errors(domain, task):
    env = suite.load(domain, task, task_kwargs={"random": 0})
    env.reset()
    with pytest.raises(CommandError, match="car0: steering"):
        env.step([float("nan"), 0.0])
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step([0.0, 0.0, 0.0])


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(ValueError, match="domains are"):
        suite.load("trak", "lane_keep")
    with pytest.raises(ValueError, match="valid tasks are .*overtake_straight"):
        suite.load("track", "overtake_straigth")
    with pytest.raises(TypeError, match="unknown task keyword.*valid"):
        suite.load("track", "lane_keep", task_kwargs={"speed": 3})
    with pytest.raises(ValueError, match="unknown tag"):
        suite.tasks_with_tag("nope")
    assert ("track", "overtake_corner") in suite.tasks_with_tag("paper")


def test_control_step_is_40_ms_with_physics_substeps():
    env = suite.load("track", "lane_keep", task_kwargs={"random": 0})
    timestep = env.reset()
    t0 = env.physics.data.time
    env.step([0.0, 0.5])
    assert env.physics.data.time - t0 == pytest.approx(0.04)
    assert env.control_timestep() == pytest.approx(0.04)
    assert timestep.first()


def test_two_agent_mode_takes_a_list_of_actions():
    env = suite.load("track", "overtake_straight", task_kwargs={"random": 0, "agents": 2})
    assert isinstance(env.action_spec(), list) and len(env.action_spec()) == 2
    timestep = env.reset()
    assert len(timestep.observation) == 2
    timestep = env.step([[0.0, 0.5], [0.0, 0.8]])
    assert len(timestep.reward) == 2
    assert env.task.applied_commands[1, 1] == pytest.approx(0.8)
    with pytest.raises(ValueError, match="expected 2 actions"):
        env.step([[0.0, 0.5]])


@pytest.mark.parametrize("domain,task", TASKS)
def test_gymnasium_adapter_passes_env_checker(domain, task):
    env = gymnasium.make(gym_adapter.env_id(domain, task)).unwrapped
    check_env(env, skip_render_check=True)
    env.close()


def test_gymnasium_reports_status_and_reward_terms():
    env = gymnasium.make("rc_testbed/OvertakeStraight-v1")
    obs, info = env.reset(seed=3)
    assert info["status"] == "running"
    for _ in range(400):
        obs, reward, terminated, truncated, info = env.step(np.array([0.0, 0.7], dtype=np.float32))
        if terminated or truncated:
            break
    assert terminated and info["status"] == "crashed"
    assert info["reward_terms"]["contact"] < 0
    env.close()


def test_domain_randomisation_changes_physics_from_the_episode_seed():
    env = suite.load("track", "lane_keep", task_kwargs={"random": 5, "randomization": True})
    env.reset()
    friction_a = env.physics.model.geom_friction[:, 0].copy()
    gain_a = env.physics.fleet.drive[0].motor_gain
    env.reset()
    assert not np.allclose(friction_a, env.physics.model.geom_friction[:, 0])
    assert gain_a != env.physics.fleet.drive[0].motor_gain
    plain = suite.load("track", "lane_keep", task_kwargs={"random": 5})
    plain.reset()
    assert plain.physics.fleet.drive[0].motor_gain == 1.0


def test_randomisation_groups_perturb_only_their_own_parameters():
    def episode(randomization):
        env = suite.load("track", "lane_keep", task_kwargs={"random": 5, "randomization": randomization})
        env.reset()
        m, task = env.physics.model, env.task
        return {
            "friction": m.geom_friction[:, 0].copy(),
            "light": m.light_diffuse.copy(),
            "cam": m.cam_pos.copy(),
            "gain": env.physics.fleet.drive[0].motor_gain,
            "delay": task.interface_profile.mean_delay_s(),
            "draws": task.randomization_draws,
        }

    nominal, everything = episode(False), episode(True)
    camera, actuators = episode("camera"), episode(["actuators"])
    np.testing.assert_array_equal(camera["friction"], nominal["friction"])
    np.testing.assert_array_equal(camera["light"], nominal["light"])
    assert not np.allclose(camera["cam"], nominal["cam"]) and camera["gain"] == 1.0
    # A group alone draws what it would draw with every group on: the same seed, the same values.
    np.testing.assert_array_equal(camera["cam"], everything["cam"])
    assert actuators["gain"] == everything["gain"] != 1.0
    assert actuators["delay"] == everything["delay"] != nominal["delay"]
    np.testing.assert_array_equal(actuators["friction"], nominal["friction"])
    with pytest.raises(ValueError, match="groups are"):
        suite.load("track", "lane_keep", task_kwargs={"randomization": "weather"})


@pytest.mark.render
def test_pixels_observation_is_a_fisheye_image():
    env = suite.load("track", "overtake_straight", task_kwargs={"random": 0, "pixels": True})
    timestep = env.reset()
    image = timestep.observation["fisheye"]
    assert image.shape == (160, 160, 3) and image.dtype == np.uint8
    assert image[80, 80].sum() > 0 and image[0, 0].sum() == 0  # centre lit, corner outside the circle
    env.step([0.0, 1.0])
    assert env.task.lens_intrinsics["fov_deg"] == pytest.approx(185.0)
    env.close()

"""The two-car tasks as PettingZoo parallel environments, and the race."""

import warnings

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test, parallel_seed_test

from rc_testbed import suite
from rc_testbed.drivers.lane_keeper import LaneKeeper
from rc_testbed.errors import TaskConfigError
from rc_testbed.suite import pettingzoo_adapter as pz
from rc_testbed.suite.race import race_statuses

TWO_CAR_TRACK_TASKS = [
    task
    for domain, task in suite.ALL_TASKS
    if domain == "track" and getattr(suite.make_config(domain, task), "n_cars", 2) >= 2
]


def run_api_test(env, num_cycles):
    """PettingZoo's own parallel API test; its complaints come as warnings, which fail here."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=num_cycles)
    complaints = [str(w.message) for w in caught if "pettingzoo" in w.filename]
    assert not complaints, complaints


def lane_keepers(env):
    """One lane keeper per car, in the lane it starts in (call after reset)."""
    states = env.dm_env.physics.car_states()
    return [LaneKeeper(env.dm_env.physics.track, pz.starting_lane(s)) for s in states]


def expert_action(env, drivers, agent):
    physics, task = env.dm_env.physics, env.dm_env.task
    seen = task.driver_states(physics, task.car_states(physics))
    car = env.possible_agents.index(agent)
    out = drivers[car].act(seen[car], [s for s in seen if s.index != car], float(physics.data.time))
    return np.array(out.command, dtype=np.float32)


def test_the_race_and_the_two_car_tasks_are_all_covered():
    assert {"race", "race_single_file", "lane_keep_two_cars", "overtake_straight"} <= set(TWO_CAR_TRACK_TASKS)
    assert "lane_keep" not in TWO_CAR_TRACK_TASKS


@pytest.mark.parametrize("task", TWO_CAR_TRACK_TASKS)
def test_every_two_car_track_task_passes_the_pettingzoo_parallel_api_test(task):
    env = pz.parallel_env("track", task, {"random": 0})
    assert env.possible_agents == ["car0", "car1"]
    run_api_test(env, num_cycles=400)
    env.close()


@pytest.mark.render
def test_with_pixels_each_agent_sees_its_own_fisheye_and_the_api_test_passes():
    env = pz.parallel_env("track", "race", {"random": 0, "pixels": True, "start_s_m": 0.0})
    observations, _ = env.reset(seed=0)
    space = env.observation_space("car0")
    assert set(space.spaces) == {"state", "fisheye"} and space["fisheye"].shape == (160, 160, 3)
    for agent, obs in observations.items():
        assert env.observation_space(agent).contains(obs), agent
        assert obs["fisheye"][80, 80].sum() > 0
    # One camera per car: two views.
    assert not np.array_equal(observations["car0"]["fisheye"], observations["car1"]["fisheye"])
    run_api_test(env, num_cycles=40)
    env.close()


@pytest.mark.parametrize("task", ["race", "overtake_straight_moving"])
def test_the_same_seed_gives_the_same_episode(task):
    parallel_seed_test(lambda: pz.parallel_env("track", task), num_cycles=60)


def test_reset_seed_repeats_an_episode_and_other_seeds_differ():
    env = pz.parallel_env("track", "race")

    def episode(seed):
        observations, _ = env.reset(seed=seed)
        trace = [observations["car0"]]
        rng = np.random.default_rng(0)
        for _ in range(20):
            actions = {agent: rng.uniform(-0.3, 1.0, 2).astype(np.float32) for agent in env.agents}
            observations, *_ = env.step(actions)
            trace.append(observations["car0"])
        return np.array(trace)

    a, b, c = episode(7), episode(7), episode(8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[0], c[0])
    env.close()


def test_the_state_vector_is_the_tasks_observation_flattened_in_spec_order():
    env = pz.parallel_env("track", "race", {"random": 3})
    observations, _ = env.reset()
    dm_obs = env.dm_env.task.get_observation(env.dm_env.physics)
    layout = env.state_layout
    assert list(layout) == [
        "speed",
        "pose",
        "progress",
        "lateral_offset",
        "heading_error",
        "others",
        "distance_to_go",
    ]
    for car, agent in enumerate(env.possible_agents):
        state = observations[agent]
        assert state.dtype == np.float32 and env.observation_space(agent).contains(state)
        for name, where in layout.items():
            np.testing.assert_allclose(state[where], np.ravel(dm_obs[car][name]), rtol=1e-6)
    track_length = env.dm_env.physics.track.length_m
    assert observations["car0"][layout["distance_to_go"]][0] == pytest.approx(2 * track_length)
    env.close()


# ----- when one car's episode ends ---------------------------------------------------------
def test_in_a_shared_task_the_car_that_left_the_track_pays_and_the_other_is_stopped():
    env = pz.parallel_env("track", "overtake_straight", {"random": 0})
    env.reset(seed=0)
    for _ in range(200):
        # car0 stands behind in its lane; car1 (the parked leader) drives off the outside edge.
        _, step_rewards, terminations, truncations, infos = env.step(
            {"car0": np.array([0.0, 0.0]), "car1": np.array([-1.0, 0.8])}
        )
        if not env.agents:
            break
    assert infos["car1"]["status"] == "off_track" and infos["car0"]["status"] == "stopped"
    assert infos["car0"]["episode_status"] == "off_track"
    assert terminations == {"car0": True, "car1": True} and not any(truncations.values())
    # The dm_control task charges both cars; the adapter only the one that left.
    assert env.dm_env.task.reward_terms[0]["off_track"] == -10.0
    assert infos["car0"]["reward_terms"]["off_track"] == 0.0 and infos["car1"]["reward_terms"]["off_track"] == -10.0
    assert step_rewards["car0"] == pytest.approx(sum(infos["car0"]["reward_terms"].values()))
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({})
    env.close()


def test_shared_statuses_name_each_cars_own_end():
    assert pz.shared_statuses("crashed", [True, True], [False, False]) == ["crashed", "crashed"]
    assert pz.shared_statuses("crashed", [True, False], [False, True]) == ["crashed", "off_track"]
    assert pz.shared_statuses("off_track", [False, False], [True, False]) == ["off_track", "stopped"]
    assert pz.shared_statuses("overtake_complete", [False, False], [False, False]) == ["overtake_complete", "stopped"]
    assert pz.shared_statuses("time_up", [False, False], [False, False]) == ["time_up", "time_up"]
    assert pz.done_flags("time_up", True) == (False, True)
    assert pz.done_flags("stopped", True) == (True, False)
    assert pz.done_flags("running", False) == (False, False)


def test_in_the_race_a_car_off_the_track_is_out_and_the_other_races_on_to_win():
    env = pz.parallel_env("track", "race", {"random": 0, "laps": 1})
    env.reset(seed=0)
    drivers = lane_keepers(env)
    out_at = None
    for step in range(1000):
        actions = {"car1": expert_action(env, drivers, "car1")}
        if "car0" in env.agents:
            actions["car0"] = np.array([1.0, 0.8], dtype=np.float32)  # full left lock: into the infield
        _, step_rewards, terminations, truncations, infos = env.step(actions)
        if out_at is None and terminations.get("car0"):
            out_at = step
            assert infos["car0"]["status"] == "off_track" and infos["car0"]["reward_terms"]["off_track"] == -10.0
            assert env.agents == ["car1"] and infos["car1"]["status"] == "running"
        if not env.agents:
            break
    assert out_at is not None and out_at < 100
    assert infos["car1"]["status"] == "won" and terminations == {"car1": True}
    assert infos["car1"]["reward_terms"]["race"] == 20.0
    # The car that is out was parked where it left the track.
    assert abs(env.dm_env.physics.car_state(0).speed_mps) < 0.2
    env.close()


def test_the_line_decides_the_race_for_both_cars_at_once():
    env = pz.parallel_env("track", "race", {"random": 1, "laps": 1, "start_s_m": 0.0})
    env.reset(seed=1)
    drivers = lane_keepers(env)
    returns = {"car0": 0.0, "car1": 0.0}
    while env.agents:
        actions = {agent: expert_action(env, drivers, agent) for agent in env.agents}
        _, step_rewards, terminations, truncations, infos = env.step(actions)
        for agent, reward in step_rewards.items():
            returns[agent] += reward
    # Lane keepers on a side-by-side grid: the inner lane (car 0's) is the shorter one.
    assert infos["car0"]["status"] == "won" and infos["car1"]["status"] == "lost"
    assert terminations == {"car0": True, "car1": True} and not any(truncations.values())
    assert infos["car0"]["reward_terms"]["race"] == 20.0 and infos["car1"]["reward_terms"]["race"] == -20.0
    assert infos["car0"]["episode_status"] == "lap_complete"
    track_length = env.dm_env.physics.track.length_m
    assert returns["car0"] == pytest.approx(track_length + 20.0, abs=0.5)
    assert track_length - 20.0 - 5.0 < returns["car1"] < track_length - 20.0
    env.close()


def test_at_the_time_limit_every_car_still_racing_is_truncated():
    env = pz.parallel_env("track", "race", {"random": 0, "time_limit_s": 1.0})
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, terminations, truncations, infos = env.step({a: np.array([0.0, 0.5]) for a in env.agents})
        steps += 1
    assert steps == 25
    assert truncations == {"car0": True, "car1": True} and not any(terminations.values())
    assert {info["status"] for info in infos.values()} == {"time_up"}
    env.close()


def test_race_statuses_rules():
    assert race_statuses(["running", "running"], [5.0, 6.0], [True, True]) == ("running", "running")
    assert race_statuses(["running", "running"], [-0.1, 0.3], [True, True]) == ("won", "lost")
    assert race_statuses(["running", "running"], [-0.1, -0.2], [True, True]) == ("lost", "won")
    assert race_statuses(["running", "running"], [-0.1, -0.1], [True, True]) == ("won", "won")
    # Leaving the track on the line is out; a car already out stays out.
    assert race_statuses(["running", "running"], [-0.1, 2.0], [False, True]) == ("off_track", "running")
    assert race_statuses(["off_track", "running"], [40.0, -0.1], [False, True]) == ("off_track", "won")


def test_single_agent_race_against_the_scripted_rival_ends_when_the_rival_wins():
    env = suite.load("track", "race", task_kwargs={"random": 0, "laps": 1})
    timestep = env.reset()
    race_terms = []
    while not timestep.last():
        timestep = env.step([0.0, 0.0])  # the ego stands on the grid
        race_terms.append(env.task.reward_terms[0]["race"])
    assert env.task.car_status == ("lost", "won") and env.task.status == "lap_complete"
    assert race_terms[-1] == -20.0 and timestep.discount == 0.0
    assert "distance_to_go" in timestep.observation


def test_race_config_errors_name_the_task():
    with pytest.raises(TaskConfigError, match="track/race: .*grid_gap_m"):
        suite.load("track", "race", task_kwargs={"lanes": ["outer", "outer"]})
    with pytest.raises(TaskConfigError, match="rival must be one of"):
        suite.load("track", "race", task_kwargs={"rival": "human"})
    with pytest.raises(TaskConfigError, match="laps"):
        suite.load("track", "race", task_kwargs={"laps": 0})


def test_adapter_errors_are_clear():
    with pytest.raises(ValueError, match="agents >= 2"):
        pz.parallel_env("track", "race", {"agents": 1})
    env = pz.parallel_env("track", "race", {"random": 0})
    env.reset()
    with pytest.raises(ValueError, match="missing \\['car1'\\]"):
        env.step({"car0": np.zeros(2)})
    with pytest.raises(ValueError, match="unknown \\['car2'\\]"):
        env.step({"car0": np.zeros(2), "car1": np.zeros(2), "car2": np.zeros(2)})
    env.close()


# ----- the scripted baseline ---------------------------------------------------------------
@pytest.mark.slow
def test_the_scripted_driver_beats_a_random_policy_in_each_seat():
    for seat, policies in enumerate([("lane_keeper", "random"), ("random", "lane_keeper")]):
        scores = pz.seat_baseline("race", policies, episodes=2, seed=0, task_kwargs={"laps": 1})
        scripted, random = scores[seat], scores[1 - seat]
        assert scripted.policy == "lane_keeper" and scripted.episodes == 2
        assert scripted.win_rate == 1.0 and random.win_rate == 0.0
        # One lap of progress plus the win, against a car that never got far.
        assert scripted.mean_return > 60.0 > 10.0 > random.mean_return
        assert all(np.isfinite([s.mean_return for s in scores]))
        assert sum(random.final_statuses.values()) == 2


def test_seat_baseline_checks_its_policies():
    with pytest.raises(ValueError, match="unknown seat policies"):
        pz.seat_baseline("race", ("lane_keeper", "teleop"), episodes=1)
    with pytest.raises(ValueError, match="one policy per seat"):
        pz.seat_baseline("race", ("lane_keeper",), episodes=1)

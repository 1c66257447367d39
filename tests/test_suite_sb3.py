"""Stable-Baselines3 takes the suite as it is: its env checker, PPO learning lane keeping, a pixel run.

SB3 is not a dependency of rc_testbed; these tests skip without it.
"""

import warnings

import numpy as np
import pytest

from rc_testbed import suite
from rc_testbed.suite import gym_adapter

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is an optional extra: pip install -e '.[rl]'")

# The "module:id" form registers the ids in SB3's spawned workers as well.
LANE_KEEP = "rc_testbed.suite.gym_adapter:rc_testbed/LaneKeep-v1"
# What a lane keeper needs to see; pose (where on the circuit) and progress (which grows all
# episode) only slow an unnormalised MLP down.
LANE_KEEP_TERMS = ["speed", "lateral_offset", "heading_error"]
# Short episodes that start rolling: the progress reward is there from the first step, so PPO
# finds driving (rather than standing still, which the lane-line penalty also pays for) quickly.
LEARNING_TASK = {"time_limit_s": 4.0, "start_speed_mps": 2.0}


def sb3_warnings(env) -> list[str]:
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    return [str(w.message) for w in caught]


@pytest.mark.parametrize("domain,task", suite.ALL_TASKS)
def test_sb3_check_env_passes_without_warnings_on_flat_state(domain, task):
    import gymnasium

    env = gymnasium.make(gym_adapter.env_id(domain, task), flat_state=True)
    assert sb3_warnings(env) == []
    env.close()


@pytest.mark.render
def test_sb3_check_env_passes_without_warnings_on_flat_state_with_pixels():
    import gymnasium

    env = gymnasium.make("rc_testbed/LaneKeepTwoCars-v1", flat_state=True, task_kwargs={"pixels": True})
    assert set(env.observation_space.spaces) == {"state", "fisheye"}
    assert sb3_warnings(env) == []
    env.close()


def test_without_flat_state_sb3_warns_about_the_others_term():
    """Why FlatState exists: `others` (n-1, 4) is neither an image nor a flat vector."""
    import gymnasium

    env = gymnasium.make("rc_testbed/LaneKeepTwoCars-v1")
    assert any("others" in message and "unconventional shape" in message for message in sb3_warnings(env))
    env.close()


def _lane_keep_envs(n_envs: int, seed: int, subprocess: bool, **env_kwargs):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    return make_vec_env(
        LANE_KEEP,
        n_envs=n_envs,
        seed=seed,
        vec_env_cls=SubprocVecEnv if subprocess else DummyVecEnv,
        vec_env_kwargs={"start_method": "spawn"} if subprocess else None,
        env_kwargs=env_kwargs,
    )


def _random_policy_returns(env, episodes: int, seed: int) -> list[float]:
    """Uniform random actions on SB3's VecEnv API (one env): the baseline any learner must beat."""
    rng = np.random.default_rng(seed)
    returns, total = [], 0.0
    env.seed(seed)
    env.reset()
    while len(returns) < episodes:
        _, reward, done, _ = env.step(rng.uniform(-1, 1, (1, 2)).astype(np.float32))
        total += float(reward[0])
        if done[0]:
            returns.append(total)
            total = 0.0
    return returns


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_ppo_with_spawned_subprocess_envs_learns_lane_keeping_beyond_a_random_policy():
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy

    env_kwargs = {"flat_state": LANE_KEEP_TERMS, "task_kwargs": LEARNING_TASK}
    train_envs = _lane_keep_envs(2, seed=0, subprocess=True, **env_kwargs)
    eval_env = _lane_keep_envs(1, seed=1000, subprocess=False, **env_kwargs)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the two env workers have the other core; a tiny MLP gains nothing from more
    try:
        random_returns = _random_policy_returns(eval_env, episodes=10, seed=1000)
        model = PPO("MlpPolicy", train_envs, n_steps=256, batch_size=64, seed=0, device="cpu")
        model.learn(total_timesteps=20_000)
        eval_env.seed(1000)
        learned_returns, _ = evaluate_policy(
            model, eval_env, n_eval_episodes=10, deterministic=True, return_episode_rewards=True
        )
    finally:
        torch.set_num_threads(threads)
        train_envs.close()
        eval_env.close()
    random_mean, learned_mean = float(np.mean(random_returns)), float(np.mean(learned_returns))
    # Rewards are metres of progress less penalties; a random policy weaves, brakes and leaves the lane.
    # Measured: random -4.4 m, PPO 12-17 m over seeds 0-2 (a PPO that stands still gets 0).
    assert learned_mean > random_mean + 5.0, (learned_mean, random_mean)
    assert learned_mean > 2.0, learned_returns  # it drives forward, not merely avoids the penalties


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.timeout(600)
def test_ppo_runs_from_the_fisheye_through_two_spawned_subprocess_envs():
    import torch
    from stable_baselines3 import PPO

    envs = _lane_keep_envs(2, seed=0, subprocess=True, flat_state=True, task_kwargs={"pixels": True, **LEARNING_TASK})
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        model = PPO("MultiInputPolicy", envs, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
        model.learn(total_timesteps=256)  # two rollouts of 2 x 128 fisheye steps, two updates
        images = model.rollout_buffer.observations["fisheye"]
    finally:
        torch.set_num_threads(threads)
        envs.close()
    assert model.num_timesteps == 256
    # The last rollout, flattened by the update: SB3 transposed the (160, 160, 3) frames for its CNN;
    # they show the track, not a blank screen.
    assert images.shape == (256, 3, 160, 160) and images.std() > 5

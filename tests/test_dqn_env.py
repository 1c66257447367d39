"""Batched arena stepping, seeded episodes and the baseline comparison."""

from __future__ import annotations

import numpy as np

from rc_testbed.dqn import RandomPolicy, VecArena, rule_action, score_policies, state_vector
from rc_testbed.dqn.env import make_env, run_episode


def test_state_vector_normalised():
    s = state_vector({"rangefinder": np.array([5.0, 2.5, 0.0]), "speed": np.array([1.5])}, 5.0)
    assert s.dtype == np.float32
    np.testing.assert_allclose(s, [1.0, 0.5, 0.0, 0.5])


def test_vec_arena_shapes_and_auto_reset():
    envs = VecArena(2, seed=0, task_kwargs={"time_limit_s": 0.4})  # 10 steps per episode
    states = envs.reset()
    assert states.shape == (2, 4) and states.dtype == np.float32
    finished_all = []
    for _ in range(10):
        states, next_states, rewards, terminals, finished = envs.step([1, 1])
        assert next_states.shape == states.shape == (2, 4) and rewards.shape == terminals.shape == (2,)
        finished_all += finished
    assert len(finished_all) == 2  # both hit the time limit on step 10 ...
    assert all(r.status == "time_up" for r in finished_all)
    assert np.all(terminals == 0)  # ... which is not terminal (bootstrapped)
    assert abs(states[0, 3]) < 1e-6  # the copies restarted at rest
    envs.close()


def test_copies_are_seeded_differently_and_reproducibly():
    a, b = VecArena(2, seed=5), VecArena(2, seed=5)
    sa, sb = a.reset(), b.reset()
    np.testing.assert_array_equal(sa, sb)
    assert not np.allclose(a.envs[0].task.obstacle_pos, a.envs[1].task.obstacle_pos)


def test_run_episode_repeats_by_seed():
    env = make_env(0, {"time_limit_s": 2.0})
    first = run_episode(env, rule_action, seed=42)
    run_episode(env, rule_action, seed=43)
    again = run_episode(env, rule_action, seed=42)
    assert first.distance_m == again.distance_m and first.steps == again.steps


def test_scores_same_seeds_for_every_policy():
    scores = score_policies({"random": RandomPolicy(), "rule": rule_action}, range(3), time_limit_s=2.0)
    assert set(scores) == {"random", "rule"}
    assert [r.seed for r in scores["random"].results] == [r.seed for r in scores["rule"].results] == [0, 1, 2]
    repeat = score_policies({"random": RandomPolicy()}, range(3), time_limit_s=2.0)
    np.testing.assert_array_equal(repeat["random"].distances, scores["random"].distances)


def test_interrupted_training_keeps_agent_and_logs(tmp_path, monkeypatch):
    from rc_testbed.dqn import DQNAgent, DQNConfig, train
    from rc_testbed.dqn.env import VecArena

    real_step, calls = VecArena.step, {"n": 0}

    def step_then_ctrl_c(self, actions):
        calls["n"] += 1
        if calls["n"] > 300:
            raise KeyboardInterrupt
        return real_step(self, actions)

    monkeypatch.setattr(VecArena, "step", step_then_ctrl_c)
    config = DQNConfig(
        frames=10_000,
        observe_frames=100,
        n_envs=2,
        action_repeat=1,  # one frame per copy and step: 300 steps are 600 frames
        demo_frames=0,  # the interrupted steps are the agent's own
        hidden=(16,),
        eval_every=10_000,
        checkpoint_every=10_000,
        task_kwargs={"n_obstacles": 0, "other_car": False},
    )
    summary = train(config, tmp_path, log=lambda *_: None)
    assert summary["interrupted"] and summary["frames"] == 600
    assert not (tmp_path / "final.pt").exists()
    agent = DQNAgent.load(tmp_path / "interrupted.pt")
    assert agent.updates == summary["updates"] > 0
    assert (tmp_path / "loss.csv").read_text().startswith("frame,updates")

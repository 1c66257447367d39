"""The DQN training loop, with the report's logs: loss history, distance per episode, evaluation score.

Outputs in `out_dir`:
  config.json          the DQNConfig
  loss.csv             frame, updates, epsilon, mean Huber loss over the last `loss_window` updates
  episodes.csv         episode, frame, distance_m, steps, status, return (training episodes, exploring)
  eval.csv             frame, median/mean distance (m) and crash fraction of greedy episodes on fixed seeds
  eval_episodes.csv    frame, episode seed, distance_m, time_s of every greedy evaluation episode
                       (what the sweep's across-seed learning curve is made of)
  ckpt_<frame>.pt      every `checkpoint_every` frames (named by that multiple), and final.pt
                       (interrupted.pt after Ctrl-C)
  loss.png, distance.png, eval.png   (plots.py)

The report's "evaluation score" was Keras' loss on the last training batch; a
greedy drive on fixed seeds says more about the policy, so that is logged
instead (the loss history is in loss.csv).
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np
import torch

from rc_testbed import interrupts
from rc_testbed.atomic import remove_stale_temporaries, write_json_atomic
from rc_testbed.dqn.actions import N_ACTIONS
from rc_testbed.dqn.agent import DQNAgent, DQNConfig, GreedyPolicy, decision_gamma, epsilon_at, lr_at, rate_steps
from rc_testbed.dqn.baselines import Score, rule_action
from rc_testbed.dqn.demonstrations import DEMO_STREAM, collect_demonstrations, mixed_batch
from rc_testbed.dqn.env import VecArena, make_env, run_episode, state_dim
from rc_testbed.dqn.recurrent import EpisodeBuilder, EpisodeReplay
from rc_testbed.dqn.replay import NStepWindows, ReplayBuffer, mirror_half
from rc_testbed.suite.base import CONTROL_TIMESTEP_S


class _Csv:
    """A CSV file kept open and flushed per row, so a killed run keeps its logs."""

    def __init__(self, path: Path, header: list[str]):
        self.handle = open(path, "w", newline="")
        self.writer = csv.writer(self.handle)
        self.writer.writerow(header)

    def row(self, *values) -> None:
        self.writer.writerow(values)
        self.handle.flush()

    def close(self) -> None:
        self.handle.close()


def evaluate_greedy(agent: DQNAgent, config: DQNConfig, env=None) -> dict:
    """Greedy episodes on seeds eval_seed.. : median and mean distance (m), crash fraction."""
    own_env = env is None
    policy = GreedyPolicy(agent)
    if own_env:
        env = make_env(0, {**config.task_kwargs, "time_limit_s": config.eval_time_limit_s})
    try:
        score = Score(
            "greedy",
            [run_episode(env, policy, config.eval_seed + k, config.actions) for k in range(config.eval_episodes)],
        )
    finally:
        if own_env:
            env.close()
    return {
        "median_distance_m": score.median_m,
        "mean_distance_m": float(score.distances.mean()),
        "crash_fraction": score.crash_fraction,
        "episodes": [(r.seed, r.distance_m, r.steps * CONTROL_TIMESTEP_S) for r in score.results],
    }


def _exploratory_actions(states: np.ndarray, config: DQNConfig, rng: np.random.Generator) -> np.ndarray | None:
    """What each copy does if it explores this step, for a `rule_exploration` share the hand rule's
    action (None without: the agent draws uniform ones, the random stream of runs before the option)."""
    if config.rule_exploration <= 0:
        return None
    uniform = rng.integers(0, N_ACTIONS, len(states))
    rule = np.array([rule_action(state) for state in states])
    return np.where(rng.random(len(states)) < config.rule_exploration, rule, uniform)


def _arena(config: DQNConfig, stream: int | None = None) -> VecArena:
    """The config's arena copies with its state and decision interval (`stream`: copies apart from the agent's)."""
    return VecArena(
        config.n_envs,
        config.seed,
        config.task_kwargs,
        config.actions,
        history=config.history,
        last_action=config.last_action,
        action_repeat=config.action_repeat,
        rate_steps=rate_steps(config),
        rule_feature=config.rule_feature,
        stream=stream,
    )


def _demonstrations(agent: DQNAgent, config: DQNConfig, loss_log: _Csv, rng, log) -> tuple[ReplayBuffer | None, dict]:
    """With `demo_frames`: the demonstrator's transitions, after `pretrain_updates` updates on them alone
    (logged at frame 0), and what they were (for summary.json); (None, {}) without."""
    if not config.demo_frames:
        return None, {}
    t0 = time.perf_counter()
    demos, episodes = collect_demonstrations(
        _arena(config, DEMO_STREAM), config.demo_frames, config.n_step, decision_gamma(config), config.demonstrator
    )
    collect_s = time.perf_counter() - t0
    losses = []
    for _ in range(config.pretrain_updates):
        losses.append(agent.update(mixed_batch(None, demos, config.batch_size, 1.0, rng)))
        if len(losses) == config.loss_window:
            loss_log.row(0, agent.updates, "0.0000", f"{np.mean(losses):.6f}")
            losses.clear()
    distances = [e.distance_m for e in episodes]
    log(
        f"demonstrations: the {config.demonstrator} drove {config.demo_frames} frames ({len(episodes)} episodes, mean "
        f"{np.mean(distances) if distances else float('nan'):.1f} m) in {collect_s:.0f} s; "
        f"{config.pretrain_updates} updates on them in {time.perf_counter() - t0 - collect_s:.0f} s"
    )
    return demos, {
        "demo_transitions": len(demos),
        "demo_episodes": len(episodes),
        "demo_s": time.perf_counter() - t0,
    }


def train(config: DQNConfig, out_dir, log=print) -> dict:
    """Train for `config.frames` frames; returns a summary (also written as summary.json)."""

    # Tiny MLPs gain nothing from intra-op threads, and these machines' cores are shared.
    torch.set_num_threads(1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)  # what a killed run left half-written
    write_json_atomic(out / "config.json", config.to_dict())
    rng = np.random.default_rng(config.seed)
    agent = DQNAgent(config)
    envs = _arena(config)
    windows = NStepWindows(config.n_envs, config.n_step, decision_gamma(config))
    eval_env = make_env(0, {**config.task_kwargs, "time_limit_s": config.eval_time_limit_s})
    dim = state_dim(config.history, config.last_action, config.rule_feature)
    # A recurrent agent learns from whole episodes (recurrent.py), the MLP from n-step transitions.
    buffer: ReplayBuffer | EpisodeReplay = (
        EpisodeReplay(config.buffer_capacity, dim, config.n_step, decision_gamma(config))
        if config.recurrent
        else ReplayBuffer(config.buffer_capacity, dim)
    )
    loss_log = _Csv(out / "loss.csv", ["frame", "updates", "epsilon", "loss"])
    episode_log = _Csv(out / "episodes.csv", ["episode", "frame", "distance_m", "steps", "status", "return"])
    eval_log = _Csv(out / "eval.csv", ["frame", "median_distance_m", "mean_distance_m", "crash_fraction"])
    eval_episode_log = _Csv(out / "eval_episodes.csv", ["frame", "seed", "distance_m", "time_s"])
    demos, demo_summary = _demonstrations(agent, config, loss_log, rng, log)

    states = envs.reset()
    running = EpisodeBuilder(states) if config.recurrent else None
    memory = agent.initial_memory(config.n_envs) if config.recurrent else None
    frame, episodes, update_debt = 0, 0, 0.0
    losses: list[float] = []
    best = 0.0
    start = time.perf_counter()
    env_time = 0.0
    next_ckpt, next_eval = config.checkpoint_every, config.eval_every
    interrupted = False
    try:
        while frame < config.frames:
            interrupts.raise_if_requested()  # a Ctrl-C a destructor swallowed
            epsilon = epsilon_at(frame, config)
            exploratory = _exploratory_actions(states, config, rng)
            if memory is not None:
                actions, memory = agent.act_recurrent(states, memory, epsilon, rng, exploratory)
            else:
                actions = agent.act(states, epsilon, rng, exploratory)
            t0 = time.perf_counter()
            new_states, next_states, rewards, terminals, finished = envs.step(actions)
            env_time += time.perf_counter() - t0
            for i in range(envs.n_envs):
                ended = bool(envs.ended[i])
                if running is not None and isinstance(buffer, EpisodeReplay):
                    episode = running.add(
                        i, actions[i], rewards[i], next_states[i], ended, bool(terminals[i]), new_states[i]
                    )
                    if episode is not None:
                        buffer.add_episode(*episode)
                else:
                    assert isinstance(buffer, ReplayBuffer)
                    for transition in windows.add(
                        i, states[i], actions[i], rewards[i], next_states[i], terminals[i], ended
                    ):
                        buffer.add(*transition)
            if memory is not None and envs.ended.any():
                memory[:, envs.ended] = 0.0  # a copy that reset starts its new episode from an empty memory
            states = new_states
            frame += int(envs.control_steps.sum())
            for result in finished:
                episodes += 1
                best = max(best, result.distance_m)
                episode_log.row(
                    episodes, frame, f"{result.distance_m:.3f}", result.steps, result.status, f"{result.return_:.3f}"
                )
            if frame >= config.observe_frames and len(buffer):
                update_debt += envs.n_envs / config.frames_per_update
                agent.set_lr(lr_at(frame, config))
                while update_debt >= 1:
                    update_debt -= 1
                    if isinstance(buffer, EpisodeReplay):
                        batch = buffer.sample(config.sequences_per_batch, config.sequence_length, config.burn_in, rng)
                    elif demos is not None:
                        assert isinstance(buffer, ReplayBuffer)
                        batch = mixed_batch(buffer, demos, config.batch_size, config.demo_ratio, rng)
                    else:
                        batch = buffer.sample(config.batch_size, rng)
                        batch = mirror_half(batch, rng, config.last_action) if config.mirror else batch
                    losses.append(agent.update(batch))
                    if len(losses) == config.loss_window:
                        loss_log.row(frame, agent.updates, f"{epsilon:.4f}", f"{np.mean(losses):.6f}")
                        losses.clear()
            if frame >= next_eval:
                next_eval += config.eval_every
                score = evaluate_greedy(agent, config, eval_env)
                eval_log.row(
                    frame,
                    f"{score['median_distance_m']:.3f}",
                    f"{score['mean_distance_m']:.3f}",
                    f"{score['crash_fraction']:.3f}",
                )
                for episode_seed, distance_m, time_s in score["episodes"]:
                    eval_episode_log.row(frame, episode_seed, f"{distance_m:.3f}", f"{time_s:.2f}")
                rate = frame / (time.perf_counter() - start)
                log(
                    f"frame {frame}  epsilon {epsilon:.3f}  episodes {episodes}  best {best:.1f} m  "
                    f"eval median {score['median_distance_m']:.1f} m  {rate:.0f} frames/s"
                )
            if frame >= next_ckpt:
                # Named by the multiple it was due at (the file keeps the exact frame): a step adds
                # n_envs x action_repeat frames, so the frame itself may be just past it.
                agent.save(out / f"ckpt_{next_ckpt:06d}.pt", frame)
                next_ckpt += config.checkpoint_every
    except KeyboardInterrupt:
        # Ctrl-C keeps what was learnt: the agent so far and every log row written.
        interrupted = True
        agent.save(out / "interrupted.pt", frame)
        log(f"interrupted at frame {frame}: saved {out / 'interrupted.pt'}")
    if not interrupted:
        agent.save(out / "final.pt", frame)
    for handle in (loss_log, episode_log, eval_log, eval_episode_log):
        handle.close()
    envs.close()
    eval_env.close()
    wall = time.perf_counter() - start
    summary = {
        "frames": frame,
        "episodes": episodes,
        "updates": agent.updates,
        "wall_s": wall,
        "env_s": env_time,
        "env_frames_per_s": frame / max(env_time, 1e-9),
        "best_distance_m": best,
        **demo_summary,
        "interrupted": interrupted,
        "final_checkpoint": str(out / ("interrupted.pt" if interrupted else "final.pt")),
    }
    write_json_atomic(out / "summary.json", summary)
    try:
        from rc_testbed.dqn.plots import plot_run  # noqa: PLC0415 - matplotlib only for the plots

        plot_run(out)
    except Exception as error:  # plots are a convenience; the CSVs are the record
        log(f"plotting failed: {error}")
    return summary

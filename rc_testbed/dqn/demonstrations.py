"""A demonstrator's transitions for DQfD (Hester et al. 2018), a mixed batch, the margin loss.

Deep Q-learning from Demonstrations keeps a demonstrator's transitions in a buffer of
their own, learns from them alone for a while before the agent acts, and then takes
a share of every batch from them. On demonstrated transitions a large-margin loss asks
the demonstrator's action to be worth `margin` more than any other action, so the
greedy policy starts as the demonstrator's and leaves it only where the TD targets of
the agent's own experience say another action is worth more than that margin.

The demonstrator is the report's hand rule (dqn/rule.py), or the privileged planner
(dqn/privileged.py), which reads every obstacle's true state: a teacher that sees more
than its student, as in learning by cheating (Chen et al. 2019). The student still
acts on its three rays alone; only its demonstrations come from the planner. Either
decides as often as the agent does (it holds each action for `action_repeat` control
steps, as the agent's transitions do), in arena copies seeded apart from the agent's
(`DEMO_STREAM`).
"""

from __future__ import annotations

import numpy as np
import torch

from rc_testbed.dqn.env import VecArena
from rc_testbed.dqn.privileged import PrivilegedPlanner
from rc_testbed.dqn.replay import NStepWindows, ReplayBuffer
from rc_testbed.dqn.rule import rule_action

DEMO_STREAM = 1  # VecArena's seed stream for the demonstrator's copies (the agent's copies have none)
DEMONSTRATORS = ("rule", "planner")


def large_margin_loss(q_values: torch.Tensor, expert_actions: torch.Tensor, margin: float) -> torch.Tensor:
    """DQfD's supervised loss, mean over the batch: max_a [Q(s, a) + margin (a != a_E)] - Q(s, a_E).

    q_values (B, n_actions), expert_actions (B,). Zero exactly where the expert's action is
    worth at least `margin` more than every other action.
    """
    margins = torch.full_like(q_values, float(margin))
    margins.scatter_(1, expert_actions[:, None], 0.0)
    expert_q = q_values.gather(1, expert_actions[:, None]).squeeze(1)
    return ((q_values + margins).max(dim=1).values - expert_q).mean()


def _demonstrator_policies(demonstrator: str, envs: VecArena) -> list:
    """One `policy(state) -> action` per copy of `envs`: the rule, or a planner bound to that copy."""
    if demonstrator not in DEMONSTRATORS:
        raise ValueError(f"demonstrator must be one of {DEMONSTRATORS}, got {demonstrator!r}")
    if demonstrator == "rule":
        return [rule_action] * envs.n_envs
    planners = [PrivilegedPlanner(envs.actions) for _ in envs.envs]
    for planner, env in zip(planners, envs.envs):
        planner.bind(env)  # as run_episode binds a privileged policy: it reads this copy's true state
    return planners


def collect_demonstrations(
    envs: VecArena, frames: int, n_step: int, gamma_per_decision: float, demonstrator: str = "rule"
) -> tuple[ReplayBuffer, list]:
    """The demonstrator drives `frames` control steps in `envs`: (its n-step transitions, its episodes).

    `demonstrator` is "rule" (the hand rule on the agent's state) or "planner" (one privileged
    planner bound to each copy, reading the copy's true state; the stored states are still the
    agent's, so the agent learns what the planner did from what the rays showed).

    `envs` should hold the agent's state history and decision interval, seeded on their own
    stream (DEMO_STREAM), so that the transitions are built exactly as the agent's are (same
    state, same n-step windows) and the two buffers can be mixed in one batch. Closes `envs`.
    """
    n_envs, repeat = envs.n_envs, envs.action_repeat
    policies = _demonstrator_policies(demonstrator, envs)
    # One transition per decision, and a decision takes at least one frame (fewer than action_repeat
    # only where an episode ends); the last step may run past `frames` by one decision per copy.
    buffer = ReplayBuffer(frames + n_envs * repeat, envs.state_dim)
    windows = NStepWindows(n_envs, n_step, gamma_per_decision)
    episodes: list = []
    try:
        states = envs.reset()
        frame = 0
        while frame < frames:
            chosen = np.array([policy(state) for policy, state in zip(policies, states)])
            new_states, next_states, rewards, terminals, finished = envs.step(chosen)
            for i in range(n_envs):
                for transition in windows.add(
                    i, states[i], chosen[i], rewards[i], next_states[i], terminals[i], bool(envs.ended[i])
                ):
                    buffer.add(*transition)
            episodes.extend(finished)
            states = new_states
            frame += int(envs.control_steps.sum())
    finally:
        envs.close()
    return buffer, episodes


def mixed_batch(
    agent_buffer: ReplayBuffer | None, demo_buffer: ReplayBuffer, batch_size: int, demo_ratio: float, rng
) -> dict[str, np.ndarray]:
    """A batch with round(demo_ratio x batch_size) demonstrated transitions (all of it without an agent
    buffer), flagged by `demo` (B,) bool, the rest from the agent's own."""
    n_demo = batch_size if agent_buffer is None or len(agent_buffer) == 0 else int(round(demo_ratio * batch_size))
    parts = [demo_buffer.sample(n_demo, rng)] if n_demo else []
    if n_demo < batch_size:
        assert agent_buffer is not None
        parts.append(agent_buffer.sample(batch_size - n_demo, rng))
    batch = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    batch["demo"] = np.arange(batch_size) < n_demo
    return batch

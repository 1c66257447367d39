"""Fast, render-free stepping of `arena/obstacle_avoid` for the DQN agent.

`VecArena` holds several copies of the task, each with its own seed, steps them
one after another with discrete actions and resets finished ones at once (the
returned state of a finished copy is the first state of its next episode; the
episode's last state is in `next_states`). Batching amortises the network's
forward pass over the copies; the physics itself (20 x 2 ms steps per 40 ms
control step) dominates and is the same per frame in a loop or a batch.

The compact state (`state_vector`) is what the report's car saw: its three
distance readings, normalised to [0, 1] by the sensor range, plus its speed.
Obstacles move, so one reading cannot tell an obstacle closing in from one
drifting away: with `history` k > 1 the agent's state adds the k - 1 most recent
rates of change of the three readings (`with_rates`), newest first, so the first
four entries stay the current state (the hand rule reads those). With `last_action`
the state ends with a one-hot of the agent's previous action (zeros at an episode's
start): the command reaches the wheels through the car's delay and servo slew, so the
wheels' angle now depends on what was asked before, which the readings do not show. With
`rule_feature` it ends with a one-hot of the action the hand rule (dqn/rule.py) would take on
the current readings: the agent can follow the rule from its first updates and learn where not to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rc_testbed import suite
from rc_testbed.dqn.actions import LEFT, N_ACTIONS, RIGHT, ActionConfig, action_to_command
from rc_testbed.dqn.rule import rule_action
from rc_testbed.suite.base import CONTROL_TIMESTEP_S

STATE_DIM = 4
SPEED_SCALE_MPS = 3.0  # speeds are divided by this (the forward action drives ~2.3 m/s)
RATE_CLIP = 2.0  # rates of change beyond +-2 x 3 m/s (a ray jumping onto or off an obstacle) are clipped
DOMAIN, TASK = "arena", "obstacle_avoid"


def state_vector(observation, max_range_m: float) -> np.ndarray:
    """[left, centre, right] / max range and speed / 3 m/s, as float32 (4,)."""
    r = np.asarray(observation["rangefinder"], dtype=np.float64) / max_range_m
    return np.concatenate([r, [observation["speed"][0] / SPEED_SCALE_MPS]]).astype(np.float32)


def state_dim(history: int = 1, last_action: bool = False, rule_feature: bool = False) -> int:
    """Length of the agent's state: 4, plus 3 rates per extra frame, plus the previous action's
    one-hot, plus the rule's action's one-hot."""
    return STATE_DIM + 3 * (history - 1) + (N_ACTIONS if last_action else 0) + (N_ACTIONS if rule_feature else 0)


def with_rates(frames: np.ndarray, max_range_m: float, steps_apart: int = 1) -> np.ndarray:
    """(n, k, 4) recent state vectors, newest first -> (n, state_dim(k)): the newest plus reading rates.

    Rate j is (reading_j - reading_j+1) per control step, in units of SPEED_SCALE_MPS
    (a wall approached head-on at 3 m/s reads -1), clipped to +-RATE_CLIP, for frames
    `steps_apart` control steps apart. (By default, `DQNConfig.rates_per_step` False, agents
    with held actions see steps_apart = 1 on frames one decision apart: their rates are k
    times these and clip at closing speeds over 1.5 m/s; that scored better, README.)
    """
    n, k, _ = frames.shape
    scale = max_range_m / (CONTROL_TIMESTEP_S * steps_apart * SPEED_SCALE_MPS)
    rates = (frames[:, :-1, :3] - frames[:, 1:, :3]) * scale  # (n, k - 1, 3)
    rates = np.clip(rates, -RATE_CLIP, RATE_CLIP).reshape(n, 3 * (k - 1))
    return np.concatenate([frames[:, 0, :], rates], axis=1).astype(np.float32)


def mirror_states(states: np.ndarray, last_action: bool = False) -> np.ndarray:
    """(n, state_dim) states seen in a mirror: left and right readings (and their rates) swapped,
    and with `last_action` the previous action's LEFT and RIGHT entries too.

    The arena, its obstacles and the wandering car are left-right symmetric in
    distribution, so a mirrored transition (with LEFT and RIGHT swapped, see
    actions.mirror_actions) is one the agent could have met: free extra data.
    """
    states = np.asarray(states, dtype=np.float32)
    swap = np.arange(states.shape[1])
    readings_end = states.shape[1] - (N_ACTIONS if last_action else 0)
    left = np.r_[0, STATE_DIM:readings_end:3]  # the left reading, then each frame's left rate
    swap[left], swap[left + 2] = left + 2, left
    if last_action:
        swap[readings_end + LEFT], swap[readings_end + RIGHT] = readings_end + RIGHT, readings_end + LEFT
    return states[:, swap]


class StateHistory:
    """The agent's state for n episodes: the last k state vectors (a reset fills all k with the
    first, so rates start at 0), with `last_action` the one-hot of the previous action and with
    `rule_feature` the one-hot of the hand rule's action on the newest readings."""

    def __init__(
        self,
        n: int,
        history: int,
        max_range_m: float,
        last_action: bool = False,
        steps_apart: int = 1,
        rule_feature: bool = False,
    ):
        if history < 1:
            raise ValueError(f"history must be >= 1, got {history}")
        self.frames = np.zeros((n, history, STATE_DIM), dtype=np.float32)
        self.previous = np.zeros((n, N_ACTIONS if last_action else 0), dtype=np.float32)
        self.max_range_m = max_range_m
        self.steps_apart = steps_apart  # control steps between frames, for the rates
        self.rule_feature = rule_feature

    def reset(self, i: int, state: np.ndarray) -> np.ndarray:
        self.frames[i] = state
        self.previous[i] = 0.0
        return self.vector(i)

    def push(self, i: int, state: np.ndarray, action: int | None = None) -> np.ndarray:
        """Add the state that `action` led to (the action is kept only with `last_action`)."""
        self.frames[i, 1:] = self.frames[i, :-1].copy()
        self.frames[i, 0] = state
        if self.previous.shape[1]:
            if action is None:
                raise ValueError("this state history keeps the last action: give push() the action taken")
            self.previous[i] = 0.0
            self.previous[i, int(action)] = 1.0
        return self.vector(i)

    def vector(self, i: int) -> np.ndarray:
        rates = with_rates(self.frames[i : i + 1], self.max_range_m, self.steps_apart)[0]
        parts = [rates, self.previous[i]]
        if self.rule_feature:
            advice = np.zeros(N_ACTIONS, dtype=np.float32)
            advice[rule_action(self.frames[i, 0])] = 1.0
            parts.append(advice)
        return np.concatenate(parts)


@dataclass
class EpisodeResult:
    """One finished episode."""

    seed: int | None
    distance_m: float  # forward distance driven (the task's progress)
    steps: int
    status: str
    return_: float


def make_env(random, task_kwargs: dict | None = None):

    return suite.load(DOMAIN, TASK, task_kwargs={**(task_kwargs or {}), "random": random})


class VecArena:
    """n copies of the arena task stepped with discrete actions; finished copies auto-reset."""

    def __init__(
        self,
        n_envs: int,
        seed: int,
        task_kwargs: dict | None = None,
        actions: ActionConfig = ActionConfig(),
        history: int = 1,
        last_action: bool = False,
        action_repeat: int = 1,
        rate_steps: int = 1,
        rule_feature: bool = False,
        stream: int | None = None,
    ):
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        # Copy i's episode sequence is seeded by (seed, i): reproducible, distinct per copy. A `stream`
        # (seed, i, stream) gives copies of the same seed whose episodes are not the agent's.
        entropy = [[seed, i] if stream is None else [seed, i, stream] for i in range(n_envs)]
        self.envs = [make_env(np.random.SeedSequence(e).generate_state(1)[0], task_kwargs) for e in entropy]
        self.actions = actions
        self.max_range_m = self.envs[0].task.config.rangefinder_max_m
        self.history = StateHistory(n_envs, history, self.max_range_m, last_action, rate_steps, rule_feature)
        self.state_dim = state_dim(history, last_action, rule_feature)
        self.action_repeat = int(action_repeat)
        self.ended = np.zeros(n_envs, dtype=bool)  # which copies' episodes ended in the last step
        self.control_steps = np.zeros(n_envs, dtype=int)  # control steps each copy took in the last step
        self._returns = np.zeros(n_envs)
        self._steps = np.zeros(n_envs, dtype=int)

    @property
    def n_envs(self) -> int:
        return len(self.envs)

    def reset(self) -> np.ndarray:
        self._returns[:] = 0
        self._steps[:] = 0
        return np.stack(
            [
                self.history.reset(i, state_vector(env.reset().observation, self.max_range_m))
                for i, env in enumerate(self.envs)
            ]
        )

    def step(self, actions):
        """Step every copy. Returns (states, next_states, rewards, terminals, finished).

        next_states (n, state_dim): the state each action led to (the last one of a finished
        episode); states (n, state_dim): where each copy is now (a new episode's first state
        after a reset). terminals (n,): 1 for crash/immobilized, 0 otherwise (a time
        limit is not terminal). finished: EpisodeResults of the episodes that ended.
        """
        n = self.n_envs
        states = np.zeros((n, self.state_dim), dtype=np.float32)
        next_states = np.zeros((n, self.state_dim), dtype=np.float32)
        rewards = np.zeros(n, dtype=np.float32)
        terminals = np.zeros(n, dtype=np.float32)
        finished: list[EpisodeResult] = []
        self.ended[:] = False
        for i, (env, action) in enumerate(zip(self.envs, actions)):
            ts, reward, taken = hold_action(env, action_to_command(action, self.actions), self.action_repeat)
            next_states[i] = self.history.push(i, state_vector(ts.observation, self.max_range_m), action)
            rewards[i] = reward
            self.control_steps[i] = taken
            self._returns[i] += reward
            self._steps[i] += taken
            if ts.last():
                self.ended[i] = True
                terminals[i] = float(ts.discount == 0.0)
                task = env.task
                finished.append(
                    EpisodeResult(
                        None, float(task.progress_m[0]), int(self._steps[i]), task.status, float(self._returns[i])
                    )
                )
                self._returns[i], self._steps[i] = 0.0, 0
                states[i] = self.history.reset(i, state_vector(env.reset().observation, self.max_range_m))
            else:
                states[i] = next_states[i]
        return states, next_states, rewards, terminals, finished

    def close(self) -> None:
        for env in self.envs:
            env.close()


def hold_action(env, command: np.ndarray, repeat: int, on_step=None):
    """Step `env` with `command` `repeat` times, or until the episode ends: (last timestep, reward sum, steps).

    `on_step(env)`, if given, is called before every control step (a video keeps every frame).
    """
    total, taken = 0.0, 0
    while True:
        if on_step is not None:
            on_step(env)
        ts = env.step(command)
        total += ts.reward
        taken += 1
        if taken == repeat or ts.last():
            return ts, total, taken


def run_episode(env, policy, seed: int, actions: ActionConfig = ActionConfig(), on_step=None) -> EpisodeResult:
    """One episode of `policy(state) -> action index` from episode seed `seed` (same seed, same world).

    A policy with `reseed(seed)` (the random baseline) is reseeded first; a policy with
    `actions` (a trained agent) drives with the action set it learnt, not `actions`, and
    one with `history` sees that many frames (`with_rates`, `rate_steps` apart), one with `last_action`
    its previous action, one with `rule_feature` the rule's action, and one with `action_repeat` k holds each action for k control steps;
    `on_step(env)`, if given, is called before every control step (play uses it to record video frames).
    """
    actions = getattr(policy, "actions", actions)
    if hasattr(policy, "begin_episode"):
        policy.begin_episode()  # a recurrent agent starts from an empty memory
    if hasattr(policy, "bind"):
        policy.bind(env)  # a privileged reference reads the arena's true state (dqn/privileged.py)
    if hasattr(policy, "reseed"):
        policy.reseed(int(seed))
    env.task.random.seed(seed)
    max_range = env.task.config.rangefinder_max_m
    history = StateHistory(
        1,
        getattr(policy, "history", 1),
        max_range,
        getattr(policy, "last_action", False),
        getattr(policy, "rate_steps", 1),
        getattr(policy, "rule_feature", False),
    )
    ts = env.reset()
    state = history.reset(0, state_vector(ts.observation, max_range))
    repeat = getattr(policy, "action_repeat", 1)
    total, steps = 0.0, 0
    while True:
        action = policy(state)
        ts, reward, taken = hold_action(env, action_to_command(action, actions), repeat, on_step)
        state = history.push(0, state_vector(ts.observation, max_range), action)
        total += reward
        steps += taken
        if ts.last():
            return EpisodeResult(seed, float(env.task.progress_m[0]), steps, env.task.status, total)

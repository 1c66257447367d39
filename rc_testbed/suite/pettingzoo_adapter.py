"""PettingZoo adapter: every car of a track task as one agent of a `ParallelEnv`.

    from rc_testbed.suite import pettingzoo_adapter
    env = pettingzoo_adapter.parallel_env("track", "race", task_kwargs={"pixels": True})
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

Needs the `pettingzoo` package (an optional extra). Agents are "car0", "car1": car i
of the scene, every one acting (the task keyword `agents`, 2 unless given).

Per agent:
  action       Box([-1, 1]^2, float32): [steering, throttle], the track tasks' action table.
  observation  pixels off: Box((n,), float32), the task's observation terms in spec
               order, flattened (`env.state_layout` maps each term to its slice; for the
               race: speed, pose (3), progress, lateral_offset, heading_error, others
               (1 x 4), distance_to_go). pixels on: Dict {"state": that vector,
               "fisheye": Box((size, size, 3), uint8)}, what an image-plus-vector
               policy takes as it is.
  reward       the sum of the car's own reward terms.
  info         status (the car's own), episode_status (the task's `status`),
               reward_terms, applied_command (after the interface's clipping).

When an agent is done. The race (suite/race.py) decides per car: a car that leaves
the track is terminated (`off_track`) and parked while the other races on; the
line decides the race, both cars terminated (`won`, `lost`); at the time limit
every car still racing is truncated (`time_up`). The other track tasks end the
episode for every car at once (the dm_control status is shared): then every car
is terminated, the game is over, and each one's own status says why: the car that
crashed or left the track says so, the other says `stopped`; at a success
(`lap_complete`, `overtake_complete`, which the scenarios measure for car 0) car 0
has it and the other car `stopped`. Those tasks charge every car the off-track
penalty when one leaves the track; here only that car pays it. At the time limit
every car is truncated (`time_up`). Done agents leave `env.agents` and send no
actions (a car whose race is over is sent straight, throttle 0).

`seat_baseline` drives every seat with a scripted policy for a few seeded episodes
and scores each seat (mean return, win rate).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from dm_env import specs
from gymnasium import spaces
from pettingzoo import ParallelEnv

from rc_testbed import suite
from rc_testbed.drivers.base import Driver
from rc_testbed.drivers.lane_keeper import LaneKeeper
from rc_testbed.drivers.overtake import OvertakeDriver
from rc_testbed.suite import rewards
from rc_testbed.suite.base import SUCCESS_STATUSES
from rc_testbed.suite.race import PARKED_COMMAND
from rc_testbed.world.fleet import CarState
from rc_testbed.world.track import LANE_INNER, LANE_OUTER, on_track

ENV_VERSION = 1  # follows the Gymnasium adapter's: the same tasks, the same vehicle interface
FAILURE_STATUSES = ("crashed", "off_track")
SEAT_POLICIES = ("lane_keeper", "overtake", "random")


def agent_name(car: int) -> str:
    return f"car{car}"


def state_layout(spec: Mapping[str, specs.Array]) -> dict[str, slice]:
    """Where each observation term (all but the fisheye) lies in the flat state vector."""
    layout, start = {}, 0
    for name, array in spec.items():
        if name == "fisheye":
            continue
        size = int(np.prod(array.shape))
        layout[name] = slice(start, start + size)
        start += size
    return layout


def flatten_state(observation: Mapping[str, np.ndarray], layout: Mapping[str, slice]) -> np.ndarray:
    """The terms of one car's observation as one float32 vector (a fresh array)."""
    return np.concatenate([np.ravel(observation[name]) for name in layout]).astype(np.float32)


def shared_statuses(episode_status: str, crashed: Sequence[bool], off_track: Sequence[bool]) -> list[str]:
    """Each acting car's own status, for tasks whose one status ends the episode for every car.

    crashed, off_track: per acting car, whether it touched something or its centre
    left the track on this step. A car that did neither, at another car's failure or
    at a success that belongs to car 0, is `stopped`.
    """
    n = len(crashed)
    if episode_status in FAILURE_STATUSES:
        return ["crashed" if c else "off_track" if o else "stopped" for c, o in zip(crashed, off_track)]
    if episode_status in SUCCESS_STATUSES:
        return [episode_status] + ["stopped"] * (n - 1)
    return [episode_status] * n


def own_reward_terms(terms: Mapping[str, float], own_status: str, config: rewards.RewardConfig) -> dict[str, float]:
    """A car's reward terms under a shared status: the off-track penalty only for the car that left the track."""
    if "off_track" not in terms:
        return dict(terms)
    return {**terms, "off_track": rewards.off_track_term(own_status == "off_track", config)}


def done_flags(status: str, episode_over: bool) -> tuple[bool, bool]:
    """(terminated, truncated) of one agent from its own status."""
    truncated = status == "time_up" or (episode_over and status == "running")
    return (status != "running" and not truncated), truncated


class RCParallelEnv(ParallelEnv):
    """One suite task with every car acting, behind PettingZoo's parallel API (see the module docstring)."""

    metadata = {"name": f"rc_testbed_parallel_v{ENV_VERSION}", "render_modes": [], "is_parallelizable": True}

    def __init__(self, domain: str, task: str, task_kwargs=None, environment_kwargs=None):
        task_kwargs = {"agents": 2, **dict(task_kwargs or {})}
        if task_kwargs["agents"] < 2:
            raise ValueError("the PettingZoo adapter needs agents >= 2; for one acting car use the Gymnasium adapter")
        self.render_mode = None
        self._env = suite.load(domain, task, task_kwargs, environment_kwargs)
        n = self._env.task.common.agents
        self.possible_agents = [agent_name(car) for car in range(n)]
        self.agents: list[str] = []
        spec = self._env.observation_spec()[0]
        self.state_layout = state_layout(spec)
        self.pixels = "fisheye" in spec
        # A task that decides per car (the race) says so; the others share one status (shared_statuses).
        self._per_car = hasattr(self._env.task, "agent_statuses")
        size = sum(s.stop - s.start for s in self.state_layout.values())
        state = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)
        observation: spaces.Space = state
        if self.pixels:
            image = spec["fisheye"]
            observation = spaces.Dict({"state": state, "fisheye": spaces.Box(0, 255, image.shape, np.uint8)})
        self._observation_spaces = {agent: observation for agent in self.possible_agents}
        self._action_spaces = {
            agent: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32) for agent in self.possible_agents
        }

    @property
    def dm_env(self):
        """The underlying dm_control environment (physics, task)."""
        return self._env

    def observation_space(self, agent: str) -> spaces.Space:
        # The same object at every call: PettingZoo seeds and checks the spaces by identity.
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_spaces[agent]

    def _observation(self, observation: Mapping[str, np.ndarray]):
        state = flatten_state(observation, self.state_layout)
        if not self.pixels:
            return state
        return {"state": state, "fisheye": np.array(observation["fisheye"], dtype=np.uint8)}

    def _own_statuses(self) -> list[str]:
        task, physics = self._env.task, self._env.physics
        if self._per_car:
            return list(task.agent_statuses())
        cars = range(task.common.agents)
        crashed = off = [False for _ in cars]
        if task.status in FAILURE_STATUSES:  # only then does it matter whose failure it was
            states, contacts = task.car_states(physics), physics.contacts()
            crashed = [any(car in pair for pair in contacts) for car in cars]
            off = [not bool(on_track(physics.track, states[car].lateral_m)) for car in cars]
        return shared_statuses(task.status, crashed, off)

    def _terms(self, car: int, status: str) -> dict[str, float]:
        task = self._env.task
        terms = task.reward_terms[car]
        if self._per_car:
            return dict(terms)
        return own_reward_terms(terms, status, task.common.reward)

    def _info(self, car: int, status: str, terms: Mapping[str, float]) -> dict:
        task = self._env.task
        return {
            "status": status,
            "episode_status": task.status,
            "reward_terms": dict(terms),
            "applied_command": task.applied_commands[car].copy(),
        }

    def reset(self, seed=None, options=None):
        if seed is not None:
            # dm_control draws every episode from the task's RandomState (as the Gymnasium adapter seeds it).
            self._env.task._random = np.random.RandomState(seed)
        timestep = self._env.reset()
        self.agents = list(self.possible_agents)
        zero = self._env.task.zero_reward_terms()
        observations = {agent: self._observation(obs) for agent, obs in zip(self.agents, timestep.observation)}
        infos = {agent: self._info(car, "running", zero) for car, agent in enumerate(self.agents)}
        return observations, infos

    def step(self, actions: Mapping[str, np.ndarray]):
        if not self.agents:
            raise RuntimeError("every agent is done: call reset() first")
        unknown = sorted(set(actions) - set(self.possible_agents))
        missing = [agent for agent in self.agents if agent not in actions]
        if unknown or missing:
            raise ValueError(
                f"actions needed for exactly the live agents {self.agents}; unknown {unknown}, missing {missing}"
            )
        commands = [
            np.asarray(actions[agent], dtype=np.float64) if agent in self.agents else PARKED_COMMAND
            for agent in self.possible_agents
        ]
        timestep = self._env.step(commands)
        statuses = self._own_statuses()
        observations, step_rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for car, agent in enumerate(self.possible_agents):
            if agent not in self.agents:
                continue
            terms = self._terms(car, statuses[car])
            observations[agent] = self._observation(timestep.observation[car])
            step_rewards[agent] = float(sum(terms.values()))
            terminations[agent], truncations[agent] = done_flags(statuses[car], timestep.last())
            infos[agent] = self._info(car, statuses[car], terms)
        self.agents = [agent for agent in self.agents if not (terminations[agent] or truncations[agent])]
        return observations, step_rewards, terminations, truncations, infos

    def close(self) -> None:
        self._env.close()


def parallel_env(domain: str, task: str, task_kwargs=None, environment_kwargs=None) -> RCParallelEnv:
    """A suite task with every car acting, as a PettingZoo `ParallelEnv` (see the module docstring)."""
    return RCParallelEnv(domain, task, task_kwargs, environment_kwargs)


# ----- scripted baseline ------------------------------------------------------------------
@dataclass(frozen=True)
class SeatScore:
    """One seat's score over a baseline's episodes."""

    agent: str
    policy: str
    episodes: int
    mean_return: float
    win_rate: float  # fraction of episodes this seat ended `won` (the race; other tasks never say it)
    final_statuses: dict[str, int] = field(default_factory=dict)  # how often each own status ended an episode

    def to_dict(self) -> dict:
        return asdict(self)


def starting_lane(state: CarState) -> int:
    """The lane a car stands in (the side of the centre line its centre is on)."""
    return LANE_INNER if state.lateral_m > 0 else LANE_OUTER


def _seat_driver(policy: str, env: RCParallelEnv, state: CarState) -> Driver | None:
    """A scripted driver for the car at `state`, in the lane it starts in; None for the random policy."""
    track = env.dm_env.physics.track
    if policy == "lane_keeper":
        return LaneKeeper(track, starting_lane(state))
    if policy == "overtake":
        return OvertakeDriver(track, starting_lane(state))
    return None


def seat_baseline(
    task: str = "race",
    policies: Sequence[str] = ("lane_keeper", "lane_keeper"),
    episodes: int = 4,
    seed: int = 0,
    domain: str = "track",
    task_kwargs: dict | None = None,
) -> list[SeatScore]:
    """Each seat's mean return and win rate over `episodes` episodes (seeds `seed`, `seed` + 1, ...).

    policies: one per seat, from SEAT_POLICIES: `lane_keeper` (its starting lane),
    `overtake` (the overtaking expert, from its starting lane) or `random` (uniform
    actions). The experts act on the cars one mean interface delay ahead
    (`task.driver_states`), as collection drives them.
    """
    unknown = sorted(set(policies) - set(SEAT_POLICIES))
    if unknown:
        raise ValueError(f"unknown seat policies {unknown}; choose from {list(SEAT_POLICIES)}")
    env = parallel_env(domain, task, task_kwargs)
    if len(policies) != len(env.possible_agents):
        env.close()
        raise ValueError(f"one policy per seat {env.possible_agents}, got {list(policies)}")
    returns = np.zeros((episodes, len(policies)))
    finals: list[Counter] = [Counter() for _ in policies]
    try:
        for episode in range(episodes):
            env.reset(seed=seed + episode)
            rng = np.random.default_rng(seed + episode)
            physics, dm_task = env.dm_env.physics, env.dm_env.task
            start = dm_task.car_states(physics)
            drivers = [_seat_driver(policy, env, start[car]) for car, policy in enumerate(policies)]
            for driver in drivers:
                if driver is not None:
                    driver.reset(np.random.default_rng(rng.integers(2**31)))
            while env.agents:
                seen = dm_task.driver_states(physics, dm_task.car_states(physics))
                actions = {}
                for car, agent in enumerate(env.possible_agents):
                    if agent not in env.agents:
                        continue
                    driver = drivers[car]
                    if driver is None:
                        actions[agent] = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
                        continue
                    out = driver.act(seen[car], [s for s in seen if s.index != car], float(physics.data.time))
                    actions[agent] = np.array(out.command)
                _, step_rewards, terminations, truncations, infos = env.step(actions)
                for agent, reward in step_rewards.items():
                    car = env.possible_agents.index(agent)
                    returns[episode, car] += reward
                    if terminations[agent] or truncations[agent]:
                        finals[car][infos[agent]["status"]] += 1
    finally:
        env.close()
    return [
        SeatScore(
            agent=agent,
            policy=policy,
            episodes=episodes,
            mean_return=float(returns[:, car].mean()),
            win_rate=finals[car]["won"] / episodes,
            final_statuses=dict(finals[car]),
        )
        for car, (agent, policy) in enumerate(zip(env.possible_agents, policies))
    ]

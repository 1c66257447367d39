"""Observation wrappers that learning libraries take as they are.

`FlatState` turns the adapter's dict of terms into what Stable-Baselines3 and most
learners expect: one flat float32 vector of every non-image term, in a fixed
order, and the fisheye kept as an image beside it when pixels are on.

    env = gymnasium.make("rc_testbed/LaneKeep-v1", flat_state=True)   # or FlatState(gymnasium.make(...))
    env.observation_space      # Box((7,), float32)
    env.get_wrapper_attr("layout")   # (StateTerm("heading_error", (1,), 0, 1), ..., StateTerm("speed", (1,), 6, 7))
    gymnasium.make("rc_testbed/LaneKeep-v1", flat_state=True, task_kwargs={"pixels": True}).observation_space
    # Dict(fisheye=Box(0, 255, (160, 160, 3), uint8), state=Box((7,), float32))

Order of the state vector: the terms in the key order of the wrapped Dict space,
which Gymnasium sorts by name (the order `gymnasium.spaces.flatten` uses too), each
flattened in C order. For the track domain that is heading_error, lateral_offset,
others (n-1 rows of gap, lateral, speed, relative yaw, one car after the other),
pose (x, y, yaw), progress, speed; for the arena others_ego_frame, pose, progress,
rangefinder (left, centre, right), speed. `FlatState.layout` names the slice of
every term, so nothing has to count indices by hand. A list of term names keeps
only those (still in that order). Values keep their units (track_tasks.py and
arena.py tabulate them); bounds are the terms' own (most are unbounded). Images
are the uint8 (H, W, C) terms.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import gymnasium
import numpy as np
from gymnasium import spaces

STATE_KEY = "state"


@dataclass(frozen=True)
class StateTerm:
    """Where one observation term lies in the flat state vector: `vector[start:stop]`."""

    name: str
    shape: tuple[int, ...]  # the term's own shape in the dict observation
    start: int
    stop: int


def is_image(space: spaces.Space) -> bool:
    """An (H, W, C) uint8 Box: what SB3's CNN policies and our fisheye term are."""
    return isinstance(space, spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 3


def state_layout(observation_space: spaces.Dict, terms: Sequence[str] | None = None) -> tuple[StateTerm, ...]:
    """The slices of the non-image terms (all, or those named in `terms`) in the space's key order."""
    state_names = [name for name, space in observation_space.spaces.items() if not is_image(space)]
    if terms is not None:
        unknown = sorted(set(terms) - set(state_names))
        if unknown or not terms:
            raise ValueError(f"unknown or no state term(s) {unknown}; this task's state terms are {state_names}")
        state_names = [name for name in state_names if name in set(terms)]
    layout, start = [], 0
    for name in state_names:
        space = observation_space[name]
        if not isinstance(space, spaces.Box):
            raise TypeError(f"state term {name!r} must be a Box to flatten, got {space}")
        shape = tuple(space.shape)
        size = int(np.prod(shape))
        layout.append(StateTerm(name, shape, start, start + size))
        start += size
    return tuple(layout)


def state_space(observation_space: spaces.Dict, layout: Sequence[StateTerm]) -> spaces.Box:
    """One float32 Box whose bounds are the terms' own bounds, flattened in layout order."""

    def bounds(which: str) -> np.ndarray:
        return np.concatenate(
            [np.asarray(getattr(observation_space[t.name], which), dtype=np.float32).ravel() for t in layout]
        )

    return spaces.Box(low=bounds("low"), high=bounds("high"), dtype=np.float32)


def flatten_state(observation: Mapping[str, np.ndarray], layout: Sequence[StateTerm]) -> np.ndarray:
    """The flat float32 state vector of one dict observation."""
    return np.concatenate([np.asarray(observation[t.name], dtype=np.float32).ravel() for t in layout])


class FlatState(gymnasium.ObservationWrapper, gymnasium.utils.RecordConstructorArgs):
    """Every non-image term as one flat float32 vector; images (the fisheye) kept as they are.

    Without an image term the observation is that vector (a Box); with one it is a
    Dict of `state` (the vector) and each image term under its own name
    (`fisheye`), which SB3's `MultiInputPolicy` takes as it is. See the module
    docstring for the order; `layout` gives each term's slice.
    """

    def __init__(self, env: gymnasium.Env, terms: Sequence[str] | None = None):
        gymnasium.utils.RecordConstructorArgs.__init__(self, terms=None if terms is None else list(terms))
        gymnasium.ObservationWrapper.__init__(self, env)
        source = env.observation_space
        if not isinstance(source, spaces.Dict):
            raise TypeError(f"FlatState wraps a Dict observation space, got {source}")
        self.layout = state_layout(source, terms)
        self._image_names = [name for name, space in source.spaces.items() if is_image(space)]
        flat = state_space(source, self.layout)
        if self._image_names:
            self.observation_space = spaces.Dict(
                {STATE_KEY: flat, **{name: source[name] for name in self._image_names}}
            )
        else:
            self.observation_space = flat

    def observation(self, observation):
        state = flatten_state(observation, self.layout)
        if not self._image_names:
            return state
        return {STATE_KEY: state, **{name: observation[name] for name in self._image_names}}

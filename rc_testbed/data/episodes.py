"""Episode numbering and seeds: which index an episode has, which seed drives it, where it came from.

These rules decide what a dataset means (a DAgger episode must never overwrite a
collected one; no training seed may ever be an evaluation seed), so they have one
owner, below every layer that uses them: collection and DAgger write by them,
training splits and reports by them, evaluation draws its trial seeds above them.

- Indices 0 .. DAGGER_FIRST_INDEX - 1 are collected episodes; DAgger round r owns
  EPISODES_PER_ROUND indices from DAGGER_FIRST_INDEX + (r - 1) * EPISODES_PER_ROUND.
- The seed of episode i of a dataset with base seed b is b * EPISODE_SEED_STRIDE + i,
  always below MAX_COLLECTION_SEED, where the held-out evaluation seeds start.
- Where an episode came from is read from what it stored (a DAgger episode's
  `config_json` holds its round); the index rule is the fallback for callers that
  have only the index.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

EPISODE_SEED_STRIDE = 10_000  # episode seed = base_seed * stride + index
MAX_COLLECTION_SEED = 1_000_000  # evaluation seeds start here (held out from every collection)
DAGGER_FIRST_INDEX = 5000  # episode indices from here on are DAgger rounds'
EPISODES_PER_ROUND = 500
MAX_ROUNDS = (EPISODE_SEED_STRIDE - DAGGER_FIRST_INDEX) // EPISODES_PER_ROUND
MAX_BASE_SEED = MAX_COLLECTION_SEED // EPISODE_SEED_STRIDE - 1


def episode_seed(base_seed: int, index: int) -> int:
    """Seed of one episode, independent of which worker runs it."""
    if not 0 <= index < EPISODE_SEED_STRIDE:
        raise ValueError(f"episode index must be in [0, {EPISODE_SEED_STRIDE}), got {index}")
    seed = base_seed * EPISODE_SEED_STRIDE + index
    if not 0 <= seed < MAX_COLLECTION_SEED:
        raise ValueError(
            f"--seed must be in [0, {MAX_BASE_SEED + 1}) so collection seeds stay "
            f"below the held-out evaluation seeds ({MAX_COLLECTION_SEED}+), got {base_seed}"
        )
    return seed


def dagger_episode_index(round_number: int, k: int) -> int:
    """Index of the k-th episode (from 0) of DAgger round `round_number` (from 1)."""
    if not 1 <= round_number <= MAX_ROUNDS:
        raise ValueError(f"round must be in [1, {MAX_ROUNDS}], got {round_number}")
    if not 0 <= k < EPISODES_PER_ROUND:
        raise ValueError(f"episode k of a round must be in [0, {EPISODES_PER_ROUND}), got {k}")
    return DAGGER_FIRST_INDEX + (round_number - 1) * EPISODES_PER_ROUND + k


def is_collected(index: int) -> bool:
    """True for an index of the collection proper (not of a DAgger round)."""
    return 0 <= index < DAGGER_FIRST_INDEX


def episode_source(index: int, attrs: Mapping[str, Any] | None = None) -> int:
    """0 for a collected episode, r for an episode of DAgger round r.

    `attrs` (an episode's decoded attributes, as the reader gives them) are the
    record: a DAgger episode stores its round under config["dagger"]["round"], a
    collected one has no "dagger" entry. Without them the index decides.
    """
    if attrs is not None and "config" in attrs:
        dagger = attrs["config"].get("dagger")
        return int(dagger["round"]) if isinstance(dagger, Mapping) else 0
    return 0 if index < DAGGER_FIRST_INDEX else (index - DAGGER_FIRST_INDEX) // EPISODES_PER_ROUND + 1

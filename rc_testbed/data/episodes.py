"""Episode numbering and seeds: which index an episode has, which seed drives it, where it came from.

These rules decide what a dataset means (a DAgger episode must never overwrite a
collected one; no training seed may ever be an evaluation seed), so they have one
owner, below every layer that uses them: collection and DAgger write by them,
training splits and reports by them, evaluation draws its trial seeds above them.

An episode comes from a *source*: 0 is the collection, r >= 1 is DAgger round r,
HUMAN_SOURCE (100) a person driving (`rc-testbed teleop`); `k` is its position within
that source.

- Indices (numbering 2, every dataset made since 2026-12-17): index = source *
  SOURCE_STRIDE + k, so a collection holds up to EPISODES_PER_SOURCE episodes and
  so does each of MAX_ROUNDS rounds. Datasets made before (no "numbering" entry in
  dataset.json, numbering 1) keep their layout: collected 0..4999, round r at
  5000 + (r - 1) * 500 + k, ten rounds; they are read as before and resumed by it.
- Seeds depend on (base seed, source, k) only, never on the numbering: the legacy
  range (collected k < 5000, rounds 1-10 with k < 500) keeps its old seeds
  base * 10000 + slot, below MAX_COLLECTION_SEED; beyond it seeds are laid out one to
  one from 2**31 up (EXTENDED_SEED_BASE). Evaluation seeds are [MAX_COLLECTION_SEED,
  EVALUATION_SEED_END), between the two: no collection seed is ever an evaluation
  seed, and every seed fits the 32 bits MuJoCo's tasks take.
- Human episodes (numbering 2 only): index HUMAN_SOURCE * SOURCE_STRIDE + k, seed
  HUMAN_SEED_BASE + k, in [EVALUATION_SEED_END, 2**31): apart from every collection
  and evaluation seed. The seed fixes the start and the randomisation, not the driving.
- Where an episode came from is read from what it stored (a DAgger episode's
  `config_json` holds its round); the index rule is the fallback for callers that
  have only the index.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

NUMBERING_VERSION = 2  # what new datasets store under "numbering" in dataset.json
LEGACY_NUMBERING = 1  # datasets without the entry

EPISODE_SEED_STRIDE = 10_000  # legacy seeds: base_seed * stride + slot
MAX_COLLECTION_SEED = 1_000_000  # evaluation seeds start here (held out from every collection)
EVALUATION_SEED_END = 2_000_000  # ... and end here (1000 evaluation seed sets of 1000 trials)
MAX_BASE_SEED = MAX_COLLECTION_SEED // EPISODE_SEED_STRIDE - 1  # 99

MAX_ROUNDS = 99  # DAgger rounds 1..99 (sources 1..99)
SOURCES = MAX_ROUNDS + 1
EXTENDED_SEED_BASE = 2**31
# Extended seeds fill [2**31, 2**32) one to one: (base, source, k) -> one seed each.
EPISODES_PER_SOURCE = (2**32 - EXTENDED_SEED_BASE) // ((MAX_BASE_SEED + 1) * SOURCES)  # 214,748
SOURCE_STRIDE = 1_000_000  # numbering 2: index = source * SOURCE_STRIDE + k

HUMAN_SOURCE = SOURCES  # 100: a person at the wheel (rc-testbed teleop)
HUMAN_SEED_BASE = EVALUATION_SEED_END

# Numbering 1 (datasets made before numbering 2), and the legacy seed slots of both.
LEGACY_DAGGER_FIRST_INDEX = 5000
LEGACY_EPISODES_PER_ROUND = 500
LEGACY_MAX_ROUNDS = (EPISODE_SEED_STRIDE - LEGACY_DAGGER_FIRST_INDEX) // LEGACY_EPISODES_PER_ROUND  # 10


def dataset_numbering(meta: Mapping[str, Any]) -> int:
    """The numbering a dataset's dataset.json says it uses (legacy when it says none)."""
    numbering = int(meta.get("numbering", LEGACY_NUMBERING))
    if numbering not in (LEGACY_NUMBERING, NUMBERING_VERSION):
        raise ValueError(f"dataset numbering {numbering} is not one this rc_testbed knows (1, 2): upgrade rc_testbed")
    return numbering


def max_episodes(source: int, numbering: int = NUMBERING_VERSION) -> int:
    """How many episodes source `source` (0: the collection, r: round r) may hold."""
    _check_source(source, numbering)
    if numbering == LEGACY_NUMBERING:
        return LEGACY_DAGGER_FIRST_INDEX if source == 0 else LEGACY_EPISODES_PER_ROUND
    return EPISODES_PER_SOURCE


def max_rounds(numbering: int = NUMBERING_VERSION) -> int:
    return LEGACY_MAX_ROUNDS if numbering == LEGACY_NUMBERING else MAX_ROUNDS


def _check_source(source: int, numbering: int) -> None:
    if not 0 <= source <= max_rounds(numbering):
        raise ValueError(f"round must be in [1, {max_rounds(numbering)}], got {source}")


def _check_position(source: int, k: int, numbering: int) -> None:
    _check_source(source, numbering)
    limit = max_episodes(source, numbering)
    if not 0 <= k < limit:
        what = "a collection" if source == 0 else "a DAgger round"
        raise ValueError(f"episode k of {what} must be in [0, {limit}), got {k}")


def episode_index(source: int, k: int, numbering: int = NUMBERING_VERSION) -> int:
    """Index (file number) of the k-th episode (from 0) of `source`."""
    _check_position(source, k, numbering)
    if numbering == LEGACY_NUMBERING:
        return k if source == 0 else LEGACY_DAGGER_FIRST_INDEX + (source - 1) * LEGACY_EPISODES_PER_ROUND + k
    return source * SOURCE_STRIDE + k


def dagger_episode_index(round_number: int, k: int, numbering: int = NUMBERING_VERSION) -> int:
    """Index of the k-th episode (from 0) of DAgger round `round_number` (from 1)."""
    if round_number < 1:
        raise ValueError(f"round must be in [1, {max_rounds(numbering)}], got {round_number}")
    return episode_index(round_number, k, numbering)


def human_episode_index(k: int) -> int:
    """Index of the k-th (from 0) episode a person drove into a dataset (numbering 2)."""
    _check_human(k)
    return HUMAN_SOURCE * SOURCE_STRIDE + k


def human_episode_seed(k: int) -> int:
    """Seed of the k-th human episode: where the cars start and what the randomisation draws."""
    _check_human(k)
    return HUMAN_SEED_BASE + k


def _check_human(k: int) -> None:
    if not 0 <= k < EPISODES_PER_SOURCE:
        raise ValueError(f"human episode k must be in [0, {EPISODES_PER_SOURCE}), got {k}")


def source_name(source: int) -> str:
    """How reports name a source: collected, dagger_round_r or human."""
    if source == HUMAN_SOURCE:
        return "human"
    return "collected" if source == 0 else f"dagger_round_{source}"


def source_of_index(index: int, numbering: int = NUMBERING_VERSION) -> int:
    """0 for a collected episode's index, r for one of DAgger round r (by the numbering's layout)."""
    if numbering == LEGACY_NUMBERING:
        if index < LEGACY_DAGGER_FIRST_INDEX:
            return 0
        return (index - LEGACY_DAGGER_FIRST_INDEX) // LEGACY_EPISODES_PER_ROUND + 1
    return index // SOURCE_STRIDE


def is_collected(index: int, numbering: int = NUMBERING_VERSION) -> bool:
    """True for an index of the collection proper (not of a DAgger round)."""
    return index >= 0 and source_of_index(index, numbering) == 0


def episode_seed(base_seed: int, k: int, source: int = 0) -> int:
    """Seed of the k-th episode of `source` (0: the collection), independent of worker and numbering."""
    if not 0 <= base_seed <= MAX_BASE_SEED:
        raise ValueError(
            f"--seed must be in [0, {MAX_BASE_SEED + 1}) so collection seeds stay "
            f"apart from the held-out evaluation seeds ({MAX_COLLECTION_SEED}+), got {base_seed}"
        )
    _check_position(source, k, NUMBERING_VERSION)
    slot = _legacy_slot(source, k)
    if slot is not None:
        return base_seed * EPISODE_SEED_STRIDE + slot
    return EXTENDED_SEED_BASE + (base_seed * SOURCES + source) * EPISODES_PER_SOURCE + k


def _legacy_slot(source: int, k: int) -> int | None:
    """The seed slot numbering 1 gave (source, k), or None outside its range."""
    if source == 0 and k < LEGACY_DAGGER_FIRST_INDEX:
        return k
    if 1 <= source <= LEGACY_MAX_ROUNDS and k < LEGACY_EPISODES_PER_ROUND:
        return LEGACY_DAGGER_FIRST_INDEX + (source - 1) * LEGACY_EPISODES_PER_ROUND + k
    return None


def episode_source(index: int, attrs: Mapping[str, Any] | None = None, numbering: int = NUMBERING_VERSION) -> int:
    """0 for a collected episode, r for an episode of DAgger round r, HUMAN_SOURCE for a person's.

    `attrs` (an episode's decoded attributes, as the reader gives them) are the
    record: a DAgger episode stores its round under config["dagger"]["round"], a
    human one its session under config["teleop"], a collected one neither. Without
    them the index decides.
    """
    if attrs is not None and "config" in attrs:
        config = attrs["config"]
        if isinstance(config.get("teleop"), Mapping):
            return HUMAN_SOURCE
        dagger = config.get("dagger")
        return int(dagger["round"]) if isinstance(dagger, Mapping) else 0
    return source_of_index(index, numbering)

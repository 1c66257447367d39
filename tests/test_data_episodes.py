"""Episode numbering and seeds (data.episodes): the rules SCHEMA.md documents, checked by hand."""

import json

import pytest

from rc_testbed.data.episodes import (
    EPISODES_PER_SOURCE,
    EVALUATION_SEED_END,
    LEGACY_NUMBERING,
    MAX_BASE_SEED,
    MAX_COLLECTION_SEED,
    MAX_ROUNDS,
    dagger_episode_index,
    dataset_numbering,
    episode_index,
    episode_seed,
    episode_source,
    is_collected,
    max_episodes,
)
from rc_testbed.deploy.evaluate import trial_seed


def test_numbering_2_gives_each_source_a_million_indices():
    assert [episode_index(0, k) for k in (0, 4999, 5000, 200_000)] == [0, 4999, 5000, 200_000]
    assert dagger_episode_index(1, 0) == 1_000_000 and dagger_episode_index(2, 499) == 2_000_499
    assert dagger_episode_index(MAX_ROUNDS, EPISODES_PER_SOURCE - 1) == 99_214_747
    assert is_collected(5000) and is_collected(EPISODES_PER_SOURCE - 1) and not is_collected(1_000_000)
    assert [episode_source(i) for i in (0, 9999, 1_000_000, 2_000_001, 99_000_000)] == [0, 0, 1, 2, 99]
    assert EPISODES_PER_SOURCE == 214_748 and MAX_ROUNDS == 99
    for bad in ((0, 0), (MAX_ROUNDS + 1, 0), (1, EPISODES_PER_SOURCE), (1, -1)):
        with pytest.raises(ValueError):
            dagger_episode_index(*bad)


def test_legacy_datasets_keep_their_layout_5000_then_500_per_round():
    old = LEGACY_NUMBERING
    assert dataset_numbering({"schema_version": 2}) == old and dataset_numbering({"numbering": 2}) == 2
    assert dagger_episode_index(1, 0, old) == 5000 and dagger_episode_index(2, 0, old) == 5500
    assert dagger_episode_index(3, 499, old) == 6499
    assert not is_collected(5000, old) and is_collected(4999, old)
    assert [episode_source(i, numbering=old) for i in (0, 4999, 5000, 5499, 5500, 9999)] == [0, 0, 1, 1, 2, 10]
    assert max_episodes(0, old) == 5000 and max_episodes(1, old) == 500
    for bad in ((11, 0), (1, 500)):
        with pytest.raises(ValueError):
            dagger_episode_index(*bad, old)


def test_seeds_keep_their_legacy_values_and_extend_one_to_one_above_the_evaluation_seeds():
    # What every dataset made before numbering 2 drew: base * 10000 + slot.
    assert episode_seed(0, 0) == 0 and episode_seed(3, 7) == 30_007
    assert episode_seed(3, 2, source=1) == 35_002 and episode_seed(3, 499, source=10) == 39_999
    assert episode_seed(MAX_BASE_SEED, 4999) < MAX_COLLECTION_SEED
    # Beyond the legacy range: distinct, above every evaluation seed, within 32 bits.
    extended = [
        episode_seed(b, k, s)
        for b in (0, 1, MAX_BASE_SEED)
        for s in (0, 1, 11, MAX_ROUNDS)
        for k in (5000, 5001, EPISODES_PER_SOURCE - 1)
        if s or k >= 5000
    ]
    extended += [episode_seed(b, 500, 1) for b in (0, 1)]
    assert len(set(extended)) == len(extended)
    assert all(EVALUATION_SEED_END <= seed < 2**32 for seed in extended)
    assert max(extended) == episode_seed(MAX_BASE_SEED, EPISODES_PER_SOURCE - 1, MAX_ROUNDS)
    # Evaluation seeds sit between the two ranges.
    assert MAX_COLLECTION_SEED == trial_seed(0, 0) and trial_seed(999, 999) == EVALUATION_SEED_END - 1
    with pytest.raises(ValueError, match="evaluation seed"):
        trial_seed(1000, 0)
    with pytest.raises(ValueError, match="--seed"):
        episode_seed(MAX_BASE_SEED + 1, 0)
    with pytest.raises(ValueError, match="episode k"):
        episode_seed(0, EPISODES_PER_SOURCE)


def test_a_new_dataset_records_its_numbering_and_a_legacy_one_is_capped(tmp_path):
    from rc_testbed.collect.episode import CollectConfig
    from rc_testbed.collect.runner import collect
    from rc_testbed.data import DatasetError, init_dataset

    legacy = tmp_path / "legacy"
    config = CollectConfig(episodes=5001, episode_seconds=0.2, image_size=16)
    init_dataset(legacy, {"config": config.to_dict(), "seed": 0})  # as a dataset made before numbering 2
    with pytest.raises(DatasetError, match="at most 5000 collected episodes"):
        collect(legacy, config, progress=False)
    new = tmp_path / "new"
    collect(new, CollectConfig(plan="laps", episodes=1, episode_seconds=0.2, image_size=16), progress=False)
    assert json.loads((new / "dataset.json").read_text())["numbering"] == 2


def test_human_episodes_have_their_own_indices_and_seeds_apart_from_collection_and_evaluation():
    from rc_testbed.data import episodes as ep

    first, last = ep.human_episode_index(0), ep.human_episode_index(ep.EPISODES_PER_SOURCE - 1)
    assert first == 100_000_000 and ep.source_of_index(first) == ep.source_of_index(last) == ep.HUMAN_SOURCE
    assert not ep.is_collected(first)
    rounds_end = ep.dagger_episode_index(ep.MAX_ROUNDS, ep.EPISODES_PER_SOURCE - 1)
    assert first > rounds_end
    seeds = {ep.human_episode_seed(k) for k in (0, 1, ep.EPISODES_PER_SOURCE - 1)}
    assert len(seeds) == 3
    assert (
        min(seeds) >= ep.EVALUATION_SEED_END and max(seeds) < ep.EXTENDED_SEED_BASE
    )  # neither evaluation nor collection
    with pytest.raises(ValueError, match="human episode k"):
        ep.human_episode_index(ep.EPISODES_PER_SOURCE)
    # The stored record decides: a teleop session's config names it human, whatever the index.
    assert ep.episode_source(5, {"config": {"teleop": {"task": "lane_keep"}}}) == ep.HUMAN_SOURCE
    assert ep.episode_source(first) == ep.HUMAN_SOURCE
    assert [ep.source_name(s) for s in (0, 3, ep.HUMAN_SOURCE)] == ["collected", "dagger_round_3", "human"]

"""Episode numbering and seeds (data.episodes): the rules SCHEMA.md documents, checked by hand."""

import pytest

from rc_testbed.data.episodes import (
    MAX_BASE_SEED,
    MAX_COLLECTION_SEED,
    MAX_ROUNDS,
    dagger_episode_index,
    episode_seed,
    episode_source,
    is_collected,
)


def test_dagger_rounds_own_500_indices_each_from_5000_as_schema_md_says():
    assert dagger_episode_index(1, 0) == 5000 and dagger_episode_index(2, 0) == 5500
    assert dagger_episode_index(3, 499) == 6499
    assert not is_collected(5000) and is_collected(4999)
    assert [episode_source(i) for i in (0, 4999, 5000, 5499, 5500, 9999)] == [0, 0, 1, 1, 2, 10]
    assert MAX_ROUNDS == 10
    for bad in ((0, 0), (MAX_ROUNDS + 1, 0), (1, 500), (1, -1)):
        with pytest.raises(ValueError):
            dagger_episode_index(*bad)


def test_every_collection_seed_stays_below_the_evaluation_seeds():
    assert episode_seed(0, 0) == 0 and episode_seed(3, 7) == 30_007
    assert episode_seed(MAX_BASE_SEED, 9_999) == MAX_COLLECTION_SEED - 1
    with pytest.raises(ValueError, match="--seed"):
        episode_seed(MAX_BASE_SEED + 1, 0)
    with pytest.raises(ValueError, match="index"):
        episode_seed(0, 10_000)

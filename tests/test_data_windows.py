"""Frame-stack windows: pure functions checked against brute force."""

import numpy as np
import pytest

from rc_testbed.data import open_dataset, windows
from rc_testbed.data.synthetic import make_synthetic_dataset


def _random_layout(rng):
    """Flat (episode, car, segment) keys of a random dataset layout, some segments of length 1."""
    eps, cars, segs = [], [], []
    for e in range(int(rng.integers(1, 4))):
        for c in range(int(rng.integers(1, 3))):
            seg = 0
            for _ in range(int(rng.integers(1, 4))):
                n = int(rng.integers(1, 12))
                eps += [e] * n
                cars += [c] * n
                segs += [seg] * n
                seg += int(rng.integers(1, 3))  # ids need not be consecutive
    return np.array(eps), np.array(cars), np.array(segs)


def _brute_ends(keys, n_frames, stride, mask):
    key = list(zip(*keys))
    out = []
    for i in range(len(key)):
        frames = [i - k * stride for k in range(n_frames)]
        if frames[-1] >= 0 and all(key[j] == key[i] for j in frames) and mask[i]:
            out.append(i)
    return np.array(out, dtype=np.int64)


def test_segment_starts_matches_brute_force():
    rng = np.random.default_rng(1)
    for _ in range(50):
        keys = _random_layout(rng)
        starts = windows.segment_starts(*keys)
        key = list(zip(*keys))
        for i in range(len(key)):
            j = i
            while j > 0 and key[j - 1] == key[i]:
                j -= 1
            assert starts[i] == j


def test_segment_boundary_between_episodes_with_equal_ids():
    # Same car and segment id in consecutive episodes must still split.
    starts = windows.segment_starts(np.array([0, 0, 1, 1]), np.zeros(4), np.zeros(4))
    assert starts.tolist() == [0, 0, 2, 2]


@pytest.mark.parametrize("n_frames,stride", [(1, 1), (2, 1), (3, 1), (3, 2), (5, 3)])
def test_valid_window_ends_match_brute_force(n_frames, stride):
    rng = np.random.default_rng(n_frames * 10 + stride)
    for _ in range(100):
        keys = _random_layout(rng)
        mask = rng.random(len(keys[0])) < 0.6
        starts = windows.segment_starts(*keys)
        got = windows.valid_window_ends(starts, n_frames, stride, mask)
        np.testing.assert_array_equal(got, _brute_ends(keys, n_frames, stride, mask))
        got_all = windows.valid_window_ends(starts, n_frames, stride)
        np.testing.assert_array_equal(got_all, _brute_ends(keys, n_frames, stride, np.ones_like(mask)))


def test_window_indices_oldest_first_and_refuse_crossing():
    starts = windows.segment_starts(np.array([0, 0, 0, 0, 1, 1, 1]))
    idx = windows.window_indices(np.array([3, 6]), starts, 3)
    assert idx.tolist() == [[1, 2, 3], [4, 5, 6]]
    assert windows.window_indices(np.array([3]), starts, 2, stride=3).tolist() == [[0, 3]]
    with pytest.raises(ValueError, match="cross a segment"):
        windows.window_indices(np.array([5]), starts, 3)
    with pytest.raises(ValueError, match="n_frames"):
        windows.valid_window_ends(starts, 0)
    with pytest.raises(ValueError, match="stride"):
        windows.window_offsets(2, 0)


def test_dataset_windows_and_stacks_match_raw_frames(tmp_path):
    make_synthetic_dataset(tmp_path, episodes=3, frames=40, image_size=16, seed=3)
    ds = open_dataset(tmp_path)
    keys = (ds.episode_id, ds.car, ds.segment)
    for n_frames, stride in [(1, 1), (3, 1), (2, 4)]:
        ends = ds.windows(n_frames, stride)
        np.testing.assert_array_equal(ends, _brute_ends(keys, n_frames, stride, ds.gate))
        assert ds.gate[ends].all()
        ungated = ds.windows(n_frames, stride, gated_only=False)
        assert len(ungated) > len(ends)
        stacks = ds.stack(ends, n_frames, stride)
        assert stacks.shape == (len(ends), n_frames, 16, 16, 3) and stacks.dtype == np.uint8
        for b, i in enumerate(ends):
            for k in range(n_frames):  # k = 0 is the oldest
                np.testing.assert_array_equal(stacks[b, k], ds.images[i - (n_frames - 1 - k) * stride])
    # Episode filter: only ends from the chosen episodes.
    ends = ds.windows(3, episodes=[1])
    assert len(ends) and set(ds.episode_id[ends].tolist()) == {1}
    # Some gated frames have ungated predecessors inside their windows: inputs only.
    ends = ds.windows(3)
    assert not ds.gate[ends - 1].all()

"""DART noise and DAgger relabelling around the scripted experts."""

import numpy as np
from drivers_harness import run

from rc_testbed.drivers.dagger import DaggerMix, dagger_labels
from rc_testbed.drivers.dart import DART
from rc_testbed.drivers.lane_keeper import LaneKeeper
from rc_testbed.drivers.leader import Leader
from rc_testbed.drivers.overtake import OvertakeDriver
from rc_testbed.world.track import LANE_INNER, LANE_OUTER, TrackConfig, lane_center_offset, on_track

TRACK = TrackConfig()
START = [(0.0, lane_center_offset(TRACK, LANE_INNER), 4.0), None]


def test_dart_labels_are_the_clean_expert_and_execution_is_noisy():
    expert = LaneKeeper(TRACK, LANE_INNER)
    dart = DART(expert, noise_std_steering=0.1, noise_std_throttle=0.05)
    log = run([dart, None], START, 6.0, seed=3)
    ego = [row[0] for row in log.states]
    clean = np.array([expert.act(state).command for state in ego])
    np.testing.assert_array_equal(log.out(0, "label_steering"), clean[:, 0])
    np.testing.assert_array_equal(log.out(0, "label_throttle"), clean[:, 1])
    noise_s = log.out(0, "steering") - clean[:, 0]
    noise_t = log.out(0, "throttle") - clean[:, 1]
    unclipped = np.abs(log.out(0, "steering")) < 1.0
    assert 0.07 < np.std(noise_s[unclipped]) < 0.13 and abs(np.mean(noise_s[unclipped])) < 0.03
    assert np.std(noise_t[np.abs(log.out(0, "throttle")) < 1.0]) > 0.03
    assert log.out(0, "gate").all() and np.all(log.out(0, "mode") == "dart")
    assert on_track(TRACK, log.series(0, "lateral_m")).all()
    # Seeded only through reset: same seed, same outputs; another seed, other noise.
    again = run([DART(LaneKeeper(TRACK, LANE_INNER), 0.1, 0.05), None], START, 6.0, seed=3)
    other = run([DART(LaneKeeper(TRACK, LANE_INNER), 0.1, 0.05), None], START, 6.0, seed=4)
    assert again.outputs == log.outputs
    assert other.outputs != log.outputs


def test_dart_around_the_stateful_overtaker_keeps_its_labels():
    own = lane_center_offset(TRACK, LANE_OUTER)
    dart = DART(OvertakeDriver(TRACK, LANE_OUTER), 0.05, 0.05)
    log = run([dart, Leader(TRACK, LANE_OUTER, 0.5)], [(17.5, own, 5.0), (24.5, own, 3.0)], 6.0, seed=1)
    relabelled = dagger_labels(
        OvertakeDriver(TRACK, LANE_OUTER), [r[0] for r in log.states], [[r[1]] for r in log.states], log.times_s
    )
    np.testing.assert_array_equal(relabelled[:, 0], log.out(0, "label_steering"))
    np.testing.assert_array_equal(relabelled[:, 1], log.out(0, "label_throttle"))
    assert "pass" in set(log.out(0, "phase"))


def test_dagger_mix_executes_the_learner_and_labels_with_the_expert():
    # A poor learner: a fixed slight left turn at half throttle.
    learner = lambda ego, others, t: (0.05, 0.5)  # noqa: E731
    mix = DaggerMix(learner, LaneKeeper(TRACK, LANE_INNER), beta=0.3)
    log = run([mix, None], START, 4.0, seed=5)
    ego = [row[0] for row in log.states]
    labels = dagger_labels(LaneKeeper(TRACK, LANE_INNER), ego, [[] for _ in ego], log.times_s)
    np.testing.assert_array_equal(labels[:, 0], log.out(0, "label_steering"))
    executed = np.stack([log.out(0, "steering"), log.out(0, "throttle")], axis=1)
    from_learner = np.all(executed == (0.05, 0.5), axis=1)
    from_expert = np.all(executed == labels, axis=1)
    assert np.all(from_learner | from_expert)
    assert 0.15 < from_expert.mean() < 0.45  # about beta
    assert log.out(0, "gate").all() and np.all(log.out(0, "mode") == "dagger")
    assert labels.shape == (len(ego), 2) and np.all(np.abs(labels) <= 1.0)

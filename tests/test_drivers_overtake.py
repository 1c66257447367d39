"""The overtake driver on real physics: stationary and slower cars, on straights and in corners."""

import numpy as np
import pytest
from drivers_harness import CONTROL_DT_S, run

from rc_testbed.drivers.leader import Leader, Stationary
from rc_testbed.drivers.overtake import OvertakeConfig, OvertakeDriver, bumper_gap_m
from rc_testbed.world.fleet import CAR_HALF_WIDTH_M
from rc_testbed.world.track import (
    LANE_INNER,
    LANE_OUTER,
    TrackConfig,
    corner_midpoints,
    in_lane,
    lane_center_offset,
    on_track,
    progress_delta,
    segment_kind,
    straight_midpoints,
)

TRACK = TrackConfig()
STRAIGHT = straight_midpoints(TRACK)["top"]
CORNER = corner_midpoints(TRACK)["top_left"]
MANOEUVRE = ("change_lane", "pass", "merge_back")

# (name, other car's speed fraction or None for stationary, lane, where the other car starts (m),
#  initial arc-length gap behind it (m), kind of track piece where the overtake must happen).
# The slower-car placements put the moment of passing mid-straight or near the corner apex.
CASES = [
    ("stationary_straight", None, LANE_INNER, STRAIGHT, 16.0, "straight"),
    ("stationary_corner_outside", None, LANE_INNER, CORNER, 16.0, "corner"),
    ("stationary_corner_inside", None, LANE_OUTER, CORNER, 16.0, "corner"),
    ("slow_straight_outside", 0.5, LANE_INNER, 24.5, 7.0, "straight"),
    ("slow_straight_inside", 0.5, LANE_OUTER, 24.5, 7.0, "straight"),
    ("slow_corner_outside", 0.6, LANE_INNER, 28.0, 12.0, "corner"),
    ("slow_corner_inside", 0.6, LANE_OUTER, 28.0, 12.0, "corner"),
]


def _settled(log):
    """Stop once the manoeuvre is over and the car has cruised for a second."""
    phases = [row[0].phase for row in log.outputs]
    return "merge_back" in phases and all(p == "cruise" for p in phases[-25:])


@pytest.mark.parametrize("name, fraction, lane, s_other, gap, where", CASES, ids=[c[0] for c in CASES])
def test_overtake(name, fraction, lane, s_other, gap, where):
    own = lane_center_offset(TRACK, lane)
    other = Stationary() if fraction is None else Leader(TRACK, lane, fraction, reference_speed_mps=6.0)
    v_other = 0.0 if fraction is None else 6.0 * fraction
    log = run(
        [OvertakeDriver(TRACK, lane), other],
        [(s_other - gap, own, 5.0), (s_other, own, v_other)],
        duration_s=16.0,
        stop=_settled,
    )
    phases = np.array([row[0].phase for row in log.outputs])
    d0, v0, s0 = (log.series(0, a) for a in ("lateral_m", "speed_mps", "s_m"))
    s1, d1 = log.series(1, "s_m"), log.series(1, "lateral_m")
    first = [int(np.argmax(phases == p)) for p in MANOEUVRE]
    assert all(phases[i] == p for i, p in zip(first, MANOEUVRE)) and first == sorted(first), list(dict.fromkeys(phases))
    assert _settled(log), f"manoeuvre not finished in time, last phase {phases[-1]}"

    assert not any(log.contacts), [(i, c) for i, c in enumerate(log.contacts) if c][:3]
    assert on_track(TRACK, d0).all()  # the car's centre never leaves the track
    manoeuvre = np.isin(phases, MANOEUVRE)
    in_pass = phases == "pass"
    free = LANE_OUTER if lane == LANE_INNER else LANE_INNER
    assert in_lane(TRACK, d0[in_pass], free, CAR_HALF_WIDTH_M - 0.05).all()  # 5 cm tolerance while passing
    # The overtake (ego's centre passing the other's) happens on the intended kind of track piece.
    rel = progress_delta(TRACK, s1, s0)
    cross = int(np.flatnonzero((rel[:-1] < 0) & (rel[1:] >= 0))[0])
    assert segment_kind(TRACK, s0[cross]) == where
    # Ends ahead and back in its own lane, with the other car still in its lane.
    final = log.states[-1]
    assert 0.5 < bumper_gap_m(TRACK, final[1], final[0]) < 0.5 * TRACK.length_m
    assert in_lane(TRACK, d0[-1], lane, CAR_HALF_WIDTH_M)
    assert in_lane(TRACK, d1, lane, CAR_HALF_WIDTH_M).all()
    if where == "straight":
        assert v0[manoeuvre].max() >= 6.0

    centre_distance = np.hypot(log.series(0, "x_m") - log.series(1, "x_m"), log.series(0, "y_m") - log.series(1, "y_m"))
    alongside = np.abs(rel) < 0.48 + 0.3  # footprints overlap along the track, with a margin
    duration = manoeuvre.sum() * CONTROL_DT_S
    print(
        f"\n{name}: pass {duration:.2f} s (change {first[0] * CONTROL_DT_S:.2f} s), top {v0[manoeuvre].max():.2f} m/s, "
        f"min centre distance {centre_distance[manoeuvre].min():.2f} m, "
        f"min lateral separation alongside {np.abs(d0 - d1)[alongside].min():.2f} m, "
        f"overtaken at s={s0[cross]:.1f} ({where})"
    )


def test_follows_without_passing_when_not_allowed():
    config = OvertakeConfig(allow_pass=False)
    own = lane_center_offset(TRACK, LANE_INNER)
    log = run(
        [OvertakeDriver(TRACK, LANE_INNER, config), Leader(TRACK, LANE_INNER, 0.6)],
        [(STRAIGHT - 16.0, own, 5.0), (STRAIGHT, own, 3.5)],
        duration_s=10.0,
    )
    phases = [row[0].phase for row in log.outputs]
    gaps = np.array([bumper_gap_m(TRACK, row[0], row[1]) for row in log.states])
    assert "follow" in phases and not set(phases) & set(MANOEUVRE)
    assert not any(log.contacts)
    assert gaps.min() > 0.5
    assert in_lane(TRACK, log.series(0, "lateral_m"), LANE_INNER, CAR_HALF_WIDTH_M).all()
    print(f"\nfollow: min gap {gaps.min():.2f} m, final gap {gaps[-1]:.2f} m")

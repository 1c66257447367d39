"""Scores of closed-loop trials, as pure functions of a trial's trace (the paper's Table II and more)."""

from __future__ import annotations

import numpy as np

from rc_testbed.world.fleet import CAR_HALF_WIDTH_M
from rc_testbed.world.track import LANES, Track, lane_center_offset


def lane_departures(track: Track, lateral_m) -> int:
    """Times the ego's footprint crossed a track edge line (rising edges), lane changes excluded."""
    lateral = np.abs(np.asarray(lateral_m, dtype=float))
    outside = lateral > track.half_width_m - CAR_HALF_WIDTH_M
    return int(np.sum(outside[1:] & ~outside[:-1]) + (1 if len(outside) and outside[0] else 0))


def cross_track_errors(track: Track, lateral_m) -> np.ndarray:
    """Distance (m) from the ego's centre to the nearest lane centre, per step."""
    lateral = np.asarray(lateral_m, dtype=float)
    centres = np.array([lane_center_offset(track, lane) for lane in LANES])
    return np.min(np.abs(lateral[:, None] - centres[None, :]), axis=1)


def lap_times(track: Track, time_s, progress_m) -> list[float]:
    """Duration (s) of each completed lap, from the signed progress trace."""
    time_s, progress = np.asarray(time_s, dtype=float), np.asarray(progress_m, dtype=float)
    laps = np.floor(progress / track.length_m)
    crossings = [0.0]
    for k in range(1, int(laps.max(initial=0)) + 1):
        crossings.append(float(time_s[np.argmax(laps >= k)]))
    crossings[0] = float(time_s[0]) if len(time_s) else 0.0
    return [b - a for a, b in zip(crossings[:-1], crossings[1:])]


def trial_scores(track: Track, trace, status: str, passed: bool | None, is_overtake: bool) -> dict:
    """One trial's row of the results (see evaluate.RESULT_KEYS)."""
    arrays = trace.as_arrays()
    lateral, progress = arrays["lateral_m"], arrays["progress_m"]
    departures = lane_departures(track, lateral)
    collided = status == "crashed"
    # A success passes (or laps) with no contact, never leaves the track and never
    # crosses an edge line: the paper's failure mode was leaving the lane after a pass.
    clean = not collided and status != "off_track" and departures == 0
    success_overtake = bool(is_overtake and passed and clean)
    return {
        "status": status,
        "success": success_overtake if is_overtake else bool(clean and status == "lap_complete"),
        "overtake_success": success_overtake if is_overtake else None,
        "collision": collided,
        "off_track": status == "off_track",
        "top_speed_kmh": float(np.max(arrays["speed_mps"]) * 3.6),
        "lane_departures": departures,
        "mean_abs_cross_track_m": float(np.mean(cross_track_errors(track, lateral))),
        "laps": float(progress[-1] / track.length_m),
        "lap_times_s": lap_times(track, arrays["time_s"], progress),
        "duration_s": float(arrays["time_s"][-1] - arrays["time_s"][0]),
    }

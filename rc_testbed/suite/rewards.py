"""Reward terms as pure functions of track-frame quantities.

The task reward is the sum of the terms; every term is reported on its own
(`task.reward_terms`, and `info["reward_terms"]` in the Gymnasium adapter).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward terms (per control step)."""

    progress_per_m: float = 1.0  # signed: driving backwards is negative
    off_lane_penalty: float = 0.1  # per step with the footprint across a lane line or the edge
    contact_penalty: float = 10.0  # per step in contact with another car or an obstacle
    off_track_penalty: float = 10.0  # once, when the episode ends off the track

    def to_dict(self) -> dict:
        return asdict(self)


def progress_term(delta_s_m: float, config: RewardConfig) -> float:
    """Signed distance gained along the track this step (m), weighted."""
    return config.progress_per_m * float(delta_s_m)


def off_lane_term(in_any_lane: bool, config: RewardConfig) -> float:
    """Penalty while the car straddles a lane line or the track edge."""
    return 0.0 if in_any_lane else -config.off_lane_penalty


def contact_term(in_contact: bool, config: RewardConfig) -> float:
    return -config.contact_penalty if in_contact else 0.0


def off_track_term(off_track: bool, config: RewardConfig) -> float:
    return -config.off_track_penalty if off_track else 0.0


def reward_terms(delta_s_m, in_any_lane, in_contact, off_track, config: RewardConfig) -> dict[str, float]:
    """All terms of one step, by name."""
    return {
        "progress": progress_term(delta_s_m, config),
        "off_lane": off_lane_term(in_any_lane, config),
        "contact": contact_term(in_contact, config),
        "off_track": off_track_term(off_track, config),
    }

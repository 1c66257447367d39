"""The frames of a session, kept as the data writer wants them: every frame, gated by the record button.

Frames before and between recordings stay in the episode (ungated) so a frame stack
ending at a recorded frame has its history, as in the scripted datasets. A reset ends
a segment (stacks never span it); "erase" un-records the latest seconds of the
person's car without dropping their frames. Pure bookkeeping: no simulator, no window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rc_testbed.data.schema import MODE_CODES


@dataclass(frozen=True)
class CarFrame:
    """One car at one frame: what it saw, what it was sent, and where it was."""

    image: np.ndarray  # uint8 (H, W, 3) fisheye
    executed: tuple[float, float]  # (steering, throttle) sent this frame
    label: tuple[float, float]  # the training label (a person's label is what they sent)
    gate: bool
    mode: str
    speed_mps: float
    pose: tuple[float, float, float]  # x_m, y_m, yaw_rad
    track: tuple[float, float, float]  # progress_m, lateral_offset_m, heading_error_rad


class EpisodeRecorder:
    """Frames of every recorded car plus the scene state, in time order."""

    def __init__(self, n_cars: int):
        self.n_cars = n_cars
        self._cars: list[list[CarFrame]] = [[] for _ in range(n_cars)]
        self._segment: list[int] = []
        self._time: list[float] = []
        self._qpos: list[np.ndarray] = []
        self._qvel: list[np.ndarray] = []
        self._next_segment = 0

    @property
    def num_frames(self) -> int:
        return len(self._time)

    def gated_frames(self, car: int) -> int:
        return sum(f.gate for f in self._cars[car])

    def add(self, cars: list[CarFrame], time_s: float, qpos: np.ndarray, qvel: np.ndarray) -> None:
        if len(cars) != self.n_cars:
            raise ValueError(f"expected {self.n_cars} car frames, got {len(cars)}")
        if self._time and self._segment[-1] == self._next_segment and time_s <= self._time[-1]:
            raise ValueError(f"time {time_s} s does not follow {self._time[-1]} s within a segment: start a new one")
        for column, frame in zip(self._cars, cars):
            column.append(frame)
        self._segment.append(self._next_segment)
        self._time.append(float(time_s))
        self._qpos.append(np.array(qpos, dtype=np.float64))
        self._qvel.append(np.array(qvel, dtype=np.float64))

    def new_segment(self) -> None:
        """The next frame starts a segment (after a reset); a segment with no frames yet is not skipped."""
        if self._segment and self._segment[-1] == self._next_segment:
            self._next_segment += 1

    def erase(self, car: int, frames: int) -> int:
        """Un-record (gate off) the last `frames` frames of `car`; returns how many were recorded."""
        column = self._cars[car]
        start = max(0, len(column) - max(0, int(frames)))
        erased = 0
        for i in range(start, len(column)):
            if column[i].gate:
                erased += 1
                column[i] = _ungated(column[i])
        return erased

    def columns(self) -> tuple[list[dict[str, np.ndarray]], dict[str, np.ndarray]]:
        """(cars, state) for `rc_testbed.data.write_episode`."""
        if not self._time:
            raise ValueError("no frames recorded")
        segment = np.array(self._segment, np.int32)
        segment -= segment[0]  # ids from 0 in every episode
        time_s = np.array(self._time, np.float64)
        cars = [_car_columns(frames, segment, time_s) for frames in self._cars]
        state = {"qpos": np.stack(self._qpos), "qvel": np.stack(self._qvel), "time_s": time_s}
        return cars, state


def _ungated(frame: CarFrame) -> CarFrame:
    mode = "lap" if frame.mode == "recovery" else frame.mode  # an erased correction is plain driving
    return CarFrame(frame.image, frame.executed, frame.label, False, mode, frame.speed_mps, frame.pose, frame.track)


def _car_columns(frames: list[CarFrame], segment: np.ndarray, time_s: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "images": np.stack([f.image for f in frames]).astype(np.uint8),
        "steering": np.array([f.label[0] for f in frames], np.float32),
        "throttle": np.array([f.label[1] for f in frames], np.float32),
        "executed_steering": np.array([f.executed[0] for f in frames], np.float32),
        "executed_throttle": np.array([f.executed[1] for f in frames], np.float32),
        "gate": np.array([f.gate for f in frames], bool),
        "mode": np.array([MODE_CODES[f.mode] for f in frames], np.uint8),
        "segment": segment.copy(),
        "time_s": time_s.copy(),
        "speed_mps": np.array([f.speed_mps for f in frames], np.float32),
        "pose": np.array([f.pose for f in frames], np.float32),
        "track": np.array([f.track for f in frames], np.float32),
    }

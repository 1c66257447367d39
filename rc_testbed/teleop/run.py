"""`rc-testbed teleop` as a library call: open the window, drive, write the episode into a dataset.

The dataset is the one `collect` writes: a new folder gets the collection settings
given here (camera size, vehicle interface, randomisation), an existing one imposes
its own, so human and scripted episodes of one dataset see the same camera through
the same chain. Human episodes take their own index range (data.episodes), so a
dataset grows by `collect`, `dagger` and `teleop` in any order. The session is
written when it ends however it ends (time up, Esc, window closed, Ctrl-C), through
the same atomic writer as `collect`: a crash loses at most the session being driven,
never an episode already on disk.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rc_testbed.collect.episode import CollectConfig
from rc_testbed.config import from_dict
from rc_testbed.data import DatasetError, finished_episodes, init_dataset, write_episode
from rc_testbed.data.episodes import (
    HUMAN_SOURCE,
    NUMBERING_VERSION,
    SOURCE_STRIDE,
    dataset_numbering,
    human_episode_index,
    source_of_index,
)
from rc_testbed.data.lock import DatasetLock
from rc_testbed.data.writer import read_meta, update_meta
from rc_testbed.teleop.loop import InputSource, drive
from rc_testbed.teleop.session import TeleopConfig, TeleopSession
from rc_testbed.teleop.window import HELP_TEXT, GamepadMap, PygameInputs, TeleopWindow, import_pygame

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TeleopResult:
    """What one session left on disk."""

    index: int | None  # the episode written (None: nothing was driven)
    path: Path | None
    frames: int
    recorded_s: float  # the person's gated time
    times: dict  # LoopTimes.summary()


def dataset_settings(root: Path, asked: dict[str, Any] | None = None) -> CollectConfig:
    """The collection settings human episodes of `root` are recorded with (creating the dataset if new).

    `asked`: CollectConfig fields the person chose (image_size, interface, randomization,
    ...). A new dataset takes them over the defaults; an existing one must already have
    them (a dataset never mixes cameras or vehicle chains) and imposes the rest.
    """
    asked = dict(asked or {})
    if (root / "dataset.json").exists():
        meta = init_dataset(root, {})  # reopen: schema version, stale temporaries
        if dataset_numbering(meta) != NUMBERING_VERSION:
            raise DatasetError(
                f"{root} numbers its episodes as rc_testbed did before numbering {NUMBERING_VERSION}, which has "
                "no range for human episodes: drive into a new folder"
            )
        stored = dict(meta["config"])
        stored.setdefault("interface", "ideal")  # datasets from before the vehicle interface
        config = from_dict(CollectConfig, stored, where=f"{root}/dataset.json config")
        changed = [key for key in asked if _json(getattr(config, key)) != _json(asked[key])]
        if changed:
            listing = "; ".join(f"{key}: {getattr(config, key)!r} here, {asked[key]!r} asked" for key in changed)
            raise DatasetError(
                f"{root} records its episodes with other settings ({listing}): drop those options to drive "
                "with the dataset's own, or drive into a new folder"
            )
        return config
    # episodes=0: `collect --out` on this folder later grows it with scripted episodes, as on any dataset.
    config = from_dict(CollectConfig, {**asked, "episodes": 0}, where="teleop settings")
    init_dataset(root, {"config": config.to_dict(), "seed": config.seed, "numbering": NUMBERING_VERSION})
    return config


def _json(value: Any) -> Any:
    """A value as dataset.json stores it (tuples become lists), to compare like with like."""
    return json.loads(json.dumps(value))


def next_human_k(root: Path) -> int:
    """The position of the next human episode: after the last one on disk."""
    human = [i - HUMAN_SOURCE * SOURCE_STRIDE for i in finished_episodes(root) if source_of_index(i) == HUMAN_SOURCE]
    return max(human) + 1 if human else 0


def teleop(
    out_dir,
    config: TeleopConfig,
    collect: dict[str, Any] | None = None,
    *,
    gamepad: GamepadMap = GamepadMap(),
    pace: bool = True,
    inputs: InputSource | None = None,
    before_tick=None,
    screenshot: Path | None = None,
) -> TeleopResult:
    """Drive one session in a window and write it into the dataset `out_dir`.

    collect: CollectConfig fields chosen for the recording (see `dataset_settings`).
    inputs: where the controls come from (default: the keyboard and gamepads of the window).
    before_tick(tick): called before each tick (tests post SDL events from it).
    screenshot: save the window's last frame there (a PNG).
    """
    pygame = import_pygame()
    window = TeleopWindow(pygame)  # NoDisplay before anything is written
    root = Path(out_dir)
    session = None
    try:
        source = inputs or PygameInputs(pygame, gamepad)
        with DatasetLock(root):
            settings = dataset_settings(root, collect)
            k = next_human_k(root)
            session = TeleopSession(config, settings, k)
            pads = getattr(source, "gamepads", [])
            logger.info(
                f"driving car {config.car} of {config.task} for {config.seconds:.0f} s "
                f"({'gamepad: ' + ', '.join(pads) if pads else 'keyboard'}; record button: {config.controls.record_mode})"
            )
            try:
                _, times = drive(
                    session,
                    source,
                    window,
                    controls=config.controls,
                    pace=pace,
                    before_tick=before_tick,
                    help_text=HELP_TEXT[config.controls.record_mode],
                )
                summary = times.summary()
            except KeyboardInterrupt:
                logger.warning("interrupted: saving the session driven so far")
                _save(root, session, k, {})
                raise
            if screenshot is not None:
                window.save(screenshot)
            return _save(root, session, k, summary)
    finally:
        window.close()
        if session is not None:
            session.close()


def _save(root: Path, session: TeleopSession, k: int, times: dict) -> TeleopResult:
    recorder = session.recorder
    if recorder.num_frames == 0:
        logger.info("nothing was driven: no episode written")
        return TeleopResult(None, None, 0, 0.0, times)
    index = human_episode_index(k)
    cars, state, attrs = session.episode(k)
    path = write_episode(root, index, cars, state, attrs)
    dt = session.env.control_timestep()
    recorded_s = recorder.gated_frames(session.human) * dt
    sessions = read_meta(root).get("teleop_sessions", [])
    sessions.append(
        {
            "index": index,
            "task": session.config.task,
            "car": session.config.car,
            "frames": recorder.num_frames,
            "recorded_s": round(recorded_s, 3),
            "record_mode": session.config.controls.record_mode,
            "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
    )
    update_meta(root, "teleop_sessions", sessions)
    logger.info(f"wrote {path}: {recorder.num_frames} frames, {recorded_s:.1f} s recorded")
    return TeleopResult(index, path, recorder.num_frames, recorded_s, times)

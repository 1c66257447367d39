"""Export speed and size: LeRobot v3 (AV1 and lossless) and DonkeyCar tubs, against the HDF5 they come from.

A small dataset of rendered frames is collected first (real fisheye images compress
as the demo's do; noise would not), then exported each way in the same run. Figures
are per frame, so they carry over to the demo's 36,575-frame dataset (README).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from rc_testbed.bench import Figure


def run(quick: bool = False) -> list[Figure]:
    try:
        import av  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError:
        return []  # the export extra is not installed: nothing to measure
    from rc_testbed.collect.episode import CollectConfig
    from rc_testbed.collect.runner import collect
    from rc_testbed.export.lerobot import export_lerobot
    from rc_testbed.export.staging import folder_bytes
    from rc_testbed.export.tub import export_tub

    episodes = 2 if quick else 4
    config = CollectConfig(plan="overtake", episodes=episodes, episode_seconds=4.0 if quick else 8.0)
    figures: list[Figure] = []
    with tempfile.TemporaryDirectory(prefix="rc_testbed-bench-export-") as folder:
        root = Path(folder)
        collect(root / "ds", config, progress=False)
        hdf5_bytes = folder_bytes(root / "ds" / "episodes")
        # Each run returns how many frames it wrote.
        runs = {
            "lerobot_av1": lambda out: export_lerobot(root / "ds", out).frames,
            "lerobot_lossless": lambda out: export_lerobot(root / "ds", out, lossless=True).frames,
            "tub": lambda out: sum(export_tub(root / "ds", out).records),
        }
        frames = 0
        for name, export in runs.items():
            start = time.perf_counter()
            frames = export(root / name)
            seconds = time.perf_counter() - start
            size = folder_bytes(root / name)
            figures.append(Figure(f"export.{name}_frames_per_s", frames / seconds, "frames/s", f"{frames} frames"))
            figures.append(
                Figure(
                    f"export.{name}_kb_per_frame",
                    size / frames / 1e3,
                    "kB/frame",
                    f"{size / hdf5_bytes:.3f} of the HDF5's size",
                )
            )
        figures.append(
            Figure("export.hdf5_kb_per_frame", hdf5_bytes / frames / 1e3, "kB/frame", "the source episodes (gzip)")
        )
    return figures

"""What a dataset holds: frames, duration, composition by mode and plan item, labels.

The paper's dataset is about 20 minutes: half overtaking, a quarter recovery,
the rest laps; these figures are how a collected dataset is compared with it.
Images are not loaded, so a summary of a large dataset takes seconds.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rc_testbed.data import schema
from rc_testbed.data.reader import Dataset, open_dataset

if TYPE_CHECKING:
    from rc_testbed.atomic import StrPath

HIST_BINS = 20  # over [-1, 1]: 0.1 wide


def _share(count: int, total: int) -> dict[str, Any]:
    return {"frames": int(count), "fraction": float(count) / total if total else 0.0}


def summarize(dataset_dir: StrPath, episodes: Iterable[int] | None = None) -> dict[str, Any]:
    """Summary figures of a dataset folder as a JSON-serialisable dict.

    frames: all cars' frames; duration_s: episode wall time (cars recorded at
    once count once); car_duration_s: video time summed over cars. Histograms
    cover gated frames only: those are the training labels.
    """
    ds = open_dataset(dataset_dir, episodes=episodes, load_images=False)
    n = ds.num_frames
    rate = float(ds.meta.get("frame_rate_hz", schema.FRAME_RATE_HZ))
    frames_per_episode = {
        e: int(a.get("num_frames", int(np.sum((ds.episode_id == e) & (ds.car == 0)))))
        for e, a in ds.episode_attrs.items()
    }
    modes: dict[str, dict[str, Any]] = {}
    for code in np.unique(ds.mode).tolist():
        sel = ds.mode == code
        entry = _share(int(sel.sum()), n)
        entry["gated_frames"] = int((sel & ds.gate).sum())
        modes[ds.mode_names.get(code, f"code_{code}")] = entry
    plan_items: dict[str, dict[str, Any]] = {}
    for e, attrs in ds.episode_attrs.items():
        item = plan_items.setdefault(str(attrs.get("plan_item", "?")), {"episodes": 0, "frames": 0})
        item["episodes"] += 1
        item["frames"] += int(np.sum(ds.episode_id == e))
    for item in plan_items.values():
        item["fraction"] = item["frames"] / n if n else 0.0
    drivers = _drivers(ds)
    edges = np.linspace(-1.0, 1.0, HIST_BINS + 1)
    gated = ds.labels[ds.gate]
    histograms = {
        name: {"edges": edges.tolist(), "counts": np.histogram(gated[:, k], bins=edges)[0].tolist()}
        for k, name in enumerate(("steering", "throttle"))
    }
    return {
        "dataset_dir": str(Path(dataset_dir)),
        "schema_version": ds.meta.get("schema_version"),
        "episodes": len(ds.episodes),
        "cars": int(len(np.unique(ds.car))),
        "segments": int(len(np.unique(ds.segment_start))),
        "frames": n,
        "frame_rate_hz": rate,
        "duration_s": sum(frames_per_episode.values()) / rate,
        "car_duration_s": n / rate,
        "gated_frames": int(ds.gate.sum()),
        "gated_fraction": float(ds.gate.mean()) if n else 0.0,
        "modes": dict(sorted(modes.items(), key=lambda kv: -kv[1]["frames"])),
        "plan_items": dict(sorted(plan_items.items(), key=lambda kv: -kv[1]["frames"])),
        "drivers": dict(sorted(drivers.items(), key=lambda kv: -kv[1]["frames"])),
        "histograms": histograms,
    }


UNNAMED_DRIVER = "scripted (unnamed)"  # episodes recorded before the `drivers` attribute: all scripted


def _drivers(ds: Dataset) -> dict[str, dict[str, Any]]:
    """Episodes, frames and gated frames per driver (a person is `human`), one car's stream at a time."""
    out: dict[str, dict[str, Any]] = {}
    for e, attrs in ds.episode_attrs.items():
        names = attrs.get("drivers") or []
        for c in np.unique(ds.car[ds.episode_id == e]).tolist():
            name = str(names[c]) if c < len(names) else UNNAMED_DRIVER
            sel = (ds.episode_id == e) & (ds.car == c)
            entry = out.setdefault(name, {"episodes": 0, "frames": 0, "gated_frames": 0})
            entry["episodes"] += 1
            entry["frames"] += int(sel.sum())
            entry["gated_frames"] += int((sel & ds.gate).sum())
    return out


def _bar(count: int, peak: int, width: int = 30) -> str:
    return "#" * (int(round(width * count / peak)) if peak else 0)


def format_summary(summary: dict[str, Any]) -> str:
    """Human-readable text of a `summarize` dict."""
    s = summary
    lines = [
        f"dataset     {s['dataset_dir']}  (schema v{s['schema_version']})",
        f"episodes    {s['episodes']}   cars {s['cars']}   segments {s['segments']}",
        f"frames      {s['frames']}  at {s['frame_rate_hz']:g} Hz",
        f"duration    {s['duration_s'] / 60:.2f} min driving, {s['car_duration_s'] / 60:.2f} min of video over all cars",
        f"gated       {s['gated_frames']} frames ({100 * s['gated_fraction']:.1f} %) are training labels",
        "",
        f"{'mode':<14}{'frames':>9}{'share':>9}{'gated':>9}",
    ]
    for name, m in s["modes"].items():
        lines.append(f"{name:<14}{m['frames']:>9}{100 * m['fraction']:>8.1f}%{m['gated_frames']:>9}")
    lines += ["", f"{'plan item':<34}{'episodes':>9}{'frames':>9}{'share':>9}"]
    for name, p in s["plan_items"].items():
        lines.append(f"{name:<34}{p['episodes']:>9}{p['frames']:>9}{100 * p['fraction']:>8.1f}%")
    lines += ["", f"{'driver (per car stream)':<34}{'streams':>9}{'frames':>9}{'gated':>9}"]
    for name, d in s.get("drivers", {}).items():
        lines.append(f"{name:<34}{d['episodes']:>9}{d['frames']:>9}{d['gated_frames']:>9}")
    for name, h in s["histograms"].items():
        lines += ["", f"{name} labels (gated frames)"]
        peak = max(h["counts"]) if h["counts"] else 0
        for lo, hi, count in zip(h["edges"][:-1], h["edges"][1:], h["counts"]):
            lines.append(f"  [{lo:+.1f}, {hi:+.1f})  {count:>7}  {_bar(count, peak)}")
    return "\n".join(lines)


def plot_summary(summary: dict[str, Any], path: StrPath) -> Path:
    """Save the steering and throttle label histograms as a PNG (matplotlib Agg)."""
    import matplotlib  # noqa: PLC0415 - matplotlib only for the plot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib only for the plot

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for ax, (name, h) in zip(axes, summary["histograms"].items()):
        edges = np.asarray(h["edges"])
        ax.bar(edges[:-1], h["counts"], width=np.diff(edges), align="edge", edgecolor="black")
        ax.set_xlim(-1, 1)
        ax.set_xlabel(f"{name} label (unit-free)")
        ax.set_ylabel("gated frames")
        ax.set_title(name)
    fig.suptitle(f"{summary['dataset_dir']}: {summary['frames']} frames, {summary['duration_s'] / 60:.1f} min")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path

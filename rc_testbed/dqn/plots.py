"""The report's three plots from a run's CSV logs: loss history, distance per episode, evaluation score."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def _read(path: Path) -> dict[str, list]:
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {key: [row[key] for row in rows] for key in (rows[0].keys() if rows else [])}


def _moving_average(values, window: int):

    values = np.asarray(values, dtype=float)
    if len(values) < window:
        return values
    kernel = np.ones(window) / window
    return np.convolve(values, kernel, mode="valid")


def plot_run(run_dir) -> list[Path]:
    """Write loss.png, distance.png and eval.png next to the CSVs; returns their paths."""
    import matplotlib  # noqa: PLC0415 - matplotlib only for the plots

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib only for the plots

    run = Path(run_dir)
    written = []
    specs = (
        ("loss.csv", "loss.png", "frame", "loss", "Loss history (Huber, mean per window)", "loss"),
        ("episodes.csv", "distance.png", "episode", "distance_m", "Distance per training episode", "distance (m)"),
        ("eval.csv", "eval.png", "frame", "median_distance_m", "Evaluation: median greedy distance", "distance (m)"),
    )
    for source, target, x_key, y_key, title, ylabel in specs:
        data = _read(run / source) if (run / source).exists() else {}
        fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
        if data.get(x_key):
            x = [float(v) for v in data[x_key]]
            y = [float(v) for v in data[y_key]]
            ax.plot(
                x,
                y,
                lw=0.8,
                alpha=0.5 if source == "episodes.csv" else 1.0,
                marker="o" if source == "eval.csv" else None,
            )
            if source == "episodes.csv" and len(y) >= 20:
                smooth = _moving_average(y, 20)
                ax.plot(x[19:], smooth, lw=1.5, label="moving average (20)")
                ax.legend()
        if source == "loss.csv":
            ax.set_yscale("log")
        ax.set_title(title)
        ax.set_xlabel(x_key)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(run / target)
        plt.close(fig)
        written.append(run / target)
    return written


def plot_curve(curve: dict, path) -> Path:
    """The sweep's evaluation curve: IQM of greedy distance across seeds with its 95 % CI band."""
    import matplotlib  # noqa: PLC0415 - matplotlib only for the plots

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib only for the plots

    points = curve["points"]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    if points:
        x = [p["frame"] for p in points]
        ax.plot(x, [p["iqm_m"] for p in points], marker="o", lw=1.2, label=f"IQM over {len(curve['runs'])} seeds")
        ax.fill_between(x, [p["ci_m"][0] for p in points], [p["ci_m"][1] for p in points], alpha=0.25, label="95 % CI")
        ax.legend()
    ax.set_title("Evaluation across seeds: greedy distance")
    ax.set_xlabel("frame")
    ax.set_ylabel("distance (m)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)

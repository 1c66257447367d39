"""Trajectory plots of both cars over the track map (the paper's figure 4)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rc_testbed.world.track import Track, centerline  # noqa: E402

CAR_COLOURS = ("tab:red", "tab:blue", "gold", "tab:green")


def draw_track(ax, track: Track) -> None:
    s = np.linspace(0, track.length_m, 800)
    for d, style in ((track.half_width_m, "-"), (-track.half_width_m, "-"), (0.0, "--")):
        x, y, _, _ = centerline(track, s, d)
        ax.plot(x, y, style, color="0.4", lw=1.0 if style == "-" else 0.7)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def plot_trajectories(track: Track, trajectories: list[np.ndarray], statuses: list[str], path, title=""):
    """trajectories: per trial an array (T, n_cars, 3). Left: trial 0 in full; right: every trial's ego path."""
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    draw_track(axes[0], track)
    if trajectories:
        first = trajectories[0]
        for car in range(first.shape[1]):
            axes[0].plot(
                first[:, car, 0],
                first[:, car, 1],
                color=CAR_COLOURS[car % 4],
                lw=1.6,
                label=("ego" if car == 0 else f"car {car}"),
            )
            axes[0].plot(first[0, car, 0], first[0, car, 1], "o", color=CAR_COLOURS[car % 4])
        axes[0].legend(loc="upper right")
        axes[0].set_title(f"trial 0 ({statuses[0]})")
    draw_track(axes[1], track)
    for trajectory, status in zip(trajectories, statuses):
        good = status in ("overtake_complete", "lap_complete", "time_up")
        axes[1].plot(trajectory[:, 0, 0], trajectory[:, 0, 1], color="tab:red" if good else "black", alpha=0.35, lw=1.0)
    axes[1].set_title(f"ego paths, {len(trajectories)} trials (black: crashed / off track)")
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

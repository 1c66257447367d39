"""LeRobot's dataset statistics (compute_stats.py of release 0.6.1), as pure functions of numpy arrays.

Per episode: min, max, mean, std, count and histogram quantiles q01..q99 of every
feature, images per channel in [0, 1] from about 100 evenly spaced frames; the dataset's
are the episodes' aggregated count-weighted. Computed in float64 (LeRobot 0.4's own image
std overflows uint8 squares; 0.6 fixed it).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)  # LeRobot's DEFAULT_QUANTILES
_QUANTILE_BINS = 5000  # LeRobot's RunningQuantileStats histogram


def feature_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """LeRobot's per-episode statistics of a (T,) or (T, k) feature: arrays of shape (1,) or (k,), count (1,)."""
    x = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    if len(x) < 2:  # LeRobot's _compute_basic_stats: quantiles are the mean
        mean = x.mean(axis=0)
        stats = {"min": x.min(axis=0), "max": x.max(axis=0), "mean": mean, "std": x.std(axis=0)}
        stats.update({_quantile_key(q): mean.copy() for q in QUANTILES})
    else:
        mean = x.mean(axis=0)
        std = np.sqrt(np.maximum(0.0, (x**2).mean(axis=0) - mean**2))
        stats = {"min": x.min(axis=0), "max": x.max(axis=0), "mean": mean, "std": std}
        per_dim = [_histogram_quantiles(x[:, i]) for i in range(x.shape[1])]
        stats.update({_quantile_key(q): np.array([d[j] for d in per_dim]) for j, q in enumerate(QUANTILES)})
    stats["count"] = np.array([len(x)], dtype=np.int64)
    return stats


def image_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """LeRobot's per-episode image statistics of uint8 (T, H, W, 3) frames: per channel (3, 1, 1), in [0, 1]."""
    sample = frames[_sample_indices(len(frames))]
    h, w = sample.shape[1:3]
    if max(h, w) >= 300:  # LeRobot's auto_downsample_height_width
        step = int(w / 150) if w > h else int(h / 150)
        sample = sample[:, ::step, ::step]
    stats = feature_stats(sample.reshape(-1, sample.shape[-1]))
    out = {k: (v / 255.0).reshape(-1, 1, 1) for k, v in stats.items() if k != "count"}
    out["count"] = np.array([len(sample)], dtype=np.int64)  # LeRobot counts the frames, not the pixels
    return out


def aggregate_stats(per_episode: Sequence[dict[str, dict[str, np.ndarray]]]) -> dict[str, dict[str, np.ndarray]]:
    """LeRobot's aggregate_stats: count-weighted means, pooled variance, min of mins, weighted quantiles."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for key in per_episode[0]:
        parts = [s[key] for s in per_episode]
        counts = np.stack([p["count"] for p in parts]).astype(np.float64)  # (E, 1)
        means = np.stack([p["mean"] for p in parts])
        weights = counts.reshape(counts.shape[0], *([1] * (means.ndim - 1)))
        total = counts.sum()
        mean = (means * weights).sum(axis=0) / total
        variances = np.stack([p["std"] ** 2 for p in parts])
        var = ((variances + (means - mean) ** 2) * weights).sum(axis=0) / total
        agg = {
            "min": np.stack([p["min"] for p in parts]).min(axis=0),
            "max": np.stack([p["max"] for p in parts]).max(axis=0),
            "mean": mean,
            "std": np.sqrt(var),
            "count": np.array([int(total)], dtype=np.int64),
        }
        for q in QUANTILES:
            agg[_quantile_key(q)] = (np.stack([p[_quantile_key(q)] for p in parts]) * weights).sum(axis=0) / total
        out[key] = agg
    return out


def _quantile_key(q: float) -> str:
    return f"q{int(q * 100):02d}"


def _histogram_quantiles(col: np.ndarray) -> list[float]:
    """LeRobot's quantile estimate: a 5000-bin histogram over [min, max], linear inside the bin."""
    edges = np.linspace(col.min() - 1e-10, col.max() + 1e-10, _QUANTILE_BINS + 1)
    cumsum = np.cumsum(np.histogram(col, bins=edges)[0])
    out = []
    for q in QUANTILES:
        target = q * len(col)
        i = int(np.searchsorted(cumsum, target))
        if i == 0 or i >= len(cumsum):
            out.append(float(edges[0] if i == 0 else edges[-1]))
            continue
        before, inside = cumsum[i - 1], cumsum[i] - cumsum[i - 1]
        out.append(
            float(edges[i] if inside == 0 else edges[i] + (target - before) / inside * (edges[i + 1] - edges[i]))
        )
    return out


def _sample_indices(n: int) -> np.ndarray:
    """LeRobot's sample_indices: n**0.75 evenly spaced frames, at least 100 (or all), at most 10,000."""
    num = max(min(100, n), min(int(n**0.75), 10_000))
    return np.round(np.linspace(0, n - 1, num)).astype(int)

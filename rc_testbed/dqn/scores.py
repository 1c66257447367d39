"""Scores over training seeds and episodes, as Agarwal et al. (2021) recommend for RL.

"Deep RL at the edge of the statistical precipice" (NeurIPS 2021, the `rliable`
package): report the interquartile mean (IQM) over all runs and episodes, with a
95 % stratified bootstrap confidence interval, rather than the mean or median
of a few seeds.

Scores are a matrix (n_runs, n_episodes): row i is training seed i, column j is
held-out episode j, the same episode (same arena, same obstacle motions) for
every row. The bootstrap resamples runs with replacement independently within
each episode column (rliable's StratifiedBootstrap, episodes as its "tasks");
with `resample_episodes=True` it first resamples the columns too, so a single
run (the hand rule, random) still gets an interval over episodes.

Pure numpy, no torch or MuJoCo: usable on any JSON of scores.
"""

from __future__ import annotations

import numpy as np


def iqm(values) -> float:
    """Interquartile mean: the mean of the middle 50 % of all values (scipy's trim_mean(x, 0.25)).

    floor(n / 4) values are cut from each end of the sorted values, as
    `scipy.stats.trim_mean` and rliable's `aggregate_iqm` do.
    """
    x = np.sort(np.asarray(values, dtype=np.float64).ravel())
    if x.size == 0:
        raise ValueError("iqm of no values")
    if not np.all(np.isfinite(x)):
        raise ValueError("iqm needs finite values")
    cut = int(0.25 * x.size)
    return float(x[cut : x.size - cut].mean())


def _as_matrix(scores) -> np.ndarray:
    m = np.asarray(scores, dtype=np.float64)
    if m.ndim == 1:
        m = m[None, :]  # one run
    if m.ndim != 2 or m.size == 0:
        raise ValueError(f"scores must be a non-empty (runs, episodes) matrix, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError("scores must be finite")
    return m


def stratified_bootstrap(
    scores,
    statistic=iqm,
    reps: int = 2000,
    seed: int = 0,
    resample_episodes: bool = True,
) -> np.ndarray:
    """The statistic of `reps` bootstrap resamples of a (runs, episodes) matrix, shape (reps,).

    Each resample draws, for every episode column, n_runs rows with replacement
    (independently per column); with resample_episodes the columns themselves are
    drawn with replacement first. Same seed, same resamples.
    """
    m = _as_matrix(scores)
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    n_runs, n_eps = m.shape
    rng = np.random.default_rng(seed)
    out = np.empty(reps)
    all_cols = np.arange(n_eps)
    for k in range(reps):
        cols = np.asarray(rng.integers(0, n_eps, size=n_eps)) if resample_episodes else all_cols  # (n_eps,)
        rows = rng.integers(0, n_runs, (n_runs, n_eps))  # (n_runs, n_eps): a row per column
        out[k] = statistic(m[rows, cols[None, :]])
    return out


def confidence_interval(
    scores,
    statistic=iqm,
    confidence: float = 0.95,
    reps: int = 2000,
    seed: int = 0,
    resample_episodes: bool = True,
) -> tuple[float, float, float]:
    """(point estimate, low, high): the statistic and its percentile bootstrap interval."""
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    m = _as_matrix(scores)
    boots = stratified_bootstrap(m, statistic, reps, seed, resample_episodes)
    alpha = (1 - confidence) / 2
    low, high = np.percentile(boots, [100 * alpha, 100 * (1 - alpha)])
    return float(statistic(m)), float(low), float(high)


def summarize(scores, reps: int = 2000, seed: int = 0, confidence: float = 0.95) -> dict:
    """IQM with its CI over all runs and episodes, plus each run's median and mean."""
    m = _as_matrix(scores)
    point, low, high = confidence_interval(m, iqm, confidence, reps, seed)
    return {
        "iqm": point,
        "iqm_ci": [low, high],
        "confidence": confidence,
        "median_per_run": [float(v) for v in np.median(m, axis=1)],
        "mean_per_run": [float(v) for v in m.mean(axis=1)],
        "runs": int(m.shape[0]),
        "episodes": int(m.shape[1]),
    }

"""Confidence intervals for success counts (k successes out of n closed-loop trials).

With 20 trials a rate is uncertain by tens of percent, so the robustness tables
quote an interval next to every count instead of a bare percentage.
"""

from __future__ import annotations

import math

Z_95 = 1.959964  # two-sided 95 % normal quantile


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, as (low, high) fractions in [0, 1].

    Wilson rather than the normal (Wald) interval because the Wald interval
    collapses to zero width at 0/n and n/n, exactly the counts a good policy gets.
    No trials: nothing is known, (0.0, 1.0).
    """
    if trials < 0 or not 0 <= successes <= max(trials, 0):
        raise ValueError(f"need 0 <= successes <= trials, got {successes}/{trials}")
    if trials == 0:
        return 0.0, 1.0
    n, p = float(trials), successes / trials
    z2 = z * z
    denominator = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # At 0/n and n/n the bound is exactly 0 or 1; pin it so rounding does not leave 1e-17.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


def format_rate(successes: int, trials: int) -> str:
    """'19/20 (76-99 %)': the count and its 95 % Wilson interval in whole percent."""
    low, high = wilson_interval(successes, trials)
    return f"{successes}/{trials} ({round(100 * low)}-{round(100 * high)} %)"

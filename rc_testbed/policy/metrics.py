"""Regression metrics for the policies: the paper's Table I reports R-squared per output."""

from __future__ import annotations

import numpy as np

OUTPUTS = ("steering", "throttle")


def r2_score(y_true: np.ndarray, y_pred: np.ndarray) -> np.ndarray:
    """Coefficient of determination per output column, as sklearn's r2_score(multioutput='raw_values').

    R^2 = 1 - sum (y - y_hat)^2 / sum (y - mean(y))^2, computed in float64.
    y_true, y_pred: (N,) or (N, K). Returns float64 (K,) (or a 0-d array for (N,)).
    A constant target column gives 1.0 if predicted exactly and 0.0 otherwise
    (sklearn's convention), so the metric never divides by zero.
    """
    y_true = np.asarray(y_true, dtype=np.float64)
    y_pred = np.asarray(y_pred, dtype=np.float64)
    if y_true.shape != y_pred.shape:
        raise ValueError(f"shapes differ: y_true {y_true.shape}, y_pred {y_pred.shape}")
    if y_true.shape[0] < 2:
        raise ValueError("R^2 needs at least two samples")
    ss_res = ((y_true - y_pred) ** 2).sum(axis=0)
    ss_tot = ((y_true - y_true.mean(axis=0)) ** 2).sum(axis=0)
    constant = ss_tot == 0
    r2 = 1.0 - ss_res / np.where(constant, 1.0, ss_tot)
    return np.where(constant, np.where(ss_res == 0, 1.0, 0.0), r2)


def regression_report(y_true: np.ndarray, y_pred: np.ndarray) -> dict[str, float]:
    """{"r2_steering", "r2_throttle", "mse_steering", "mse_throttle"} for (N, 2) arrays."""
    r2 = r2_score(y_true, y_pred)
    mse = ((np.asarray(y_true, np.float64) - np.asarray(y_pred, np.float64)) ** 2).mean(axis=0)
    report = {}
    for k, name in enumerate(OUTPUTS):
        report[f"r2_{name}"] = float(r2[k])
        report[f"mse_{name}"] = float(mse[k])
    return report

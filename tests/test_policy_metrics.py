import numpy as np
import pytest

from rc_testbed.policy.metrics import r2_score, regression_report


def _reference_r2(y, p):
    """Textbook definition, one column at a time, in plain Python."""
    mean = sum(y) / len(y)
    ss_res = sum((a - b) ** 2 for a, b in zip(y, p))
    ss_tot = sum((a - mean) ** 2 for a in y)
    return 1.0 - ss_res / ss_tot


def test_r2_matches_reference_per_column():
    rng = np.random.default_rng(3)
    y = rng.normal(size=(200, 2))
    p = y + rng.normal(scale=[0.3, 1.0], size=(200, 2))
    got = r2_score(y, p)
    for k in range(2):
        assert got[k] == pytest.approx(_reference_r2(list(y[:, k]), list(p[:, k])), rel=1e-12)
    # R^2 of a least-squares linear fit equals the squared Pearson correlation.
    x = rng.normal(size=300)
    t = 2.0 * x + rng.normal(size=300)
    slope, intercept = np.polyfit(x, t, 1)
    assert r2_score(t, slope * x + intercept) == pytest.approx(np.corrcoef(x, t)[0, 1] ** 2, rel=1e-9)


def test_r2_known_values():
    y = np.array([[1.0, -1.0], [2.0, 0.0], [3.0, 1.0]])
    assert np.allclose(r2_score(y, y), 1.0)
    assert np.allclose(r2_score(y, np.repeat(y.mean(0, keepdims=True), 3, axis=0)), 0.0)
    assert r2_score(y, -y)[1] == pytest.approx(-3.0)  # worse than the mean is negative
    const = np.ones((4, 1))
    assert r2_score(const, const)[0] == 1.0 and r2_score(const, const * 0.5)[0] == 0.0
    with pytest.raises(ValueError):
        r2_score(y, y[:, :1])


def test_regression_report_keys():
    y = np.array([[0.1, 0.2], [0.3, -0.2], [-0.5, 0.0]])
    rep = regression_report(y, y * 0.9)
    assert set(rep) == {"r2_steering", "r2_throttle", "mse_steering", "mse_throttle"}
    assert rep["mse_steering"] == pytest.approx(np.mean((0.1 * y[:, 0]) ** 2))

"""Schema validation: every bad column is rejected with its name in the message."""

import numpy as np
import pytest

from rc_testbed.data import schema
from rc_testbed.data.synthetic import synthetic_episode


@pytest.fixture
def episode():
    return synthetic_episode(np.random.default_rng(0), 0, 20, 16)


def test_synthetic_episode_is_valid(episode):
    dims = schema.validate_episode(*episode)
    assert dims["T"] == 20 and dims["H"] == dims["W"] == 16
    assert dims["nq"] == episode[1]["qpos"].shape[1]


def test_column_table_is_consistent():
    names = [c.name for c in schema.CAR_COLUMNS]
    assert len(names) == len(set(names))
    for col in schema.CAR_COLUMNS + schema.STATE_COLUMNS:
        np.dtype(col.dtype)  # a real numpy dtype
        assert col.shape[0] == "T" and col.unit and col.meaning
    assert {c.name for c in schema.CAR_COLUMNS if c.label} == {"steering", "throttle"}
    assert set(schema.MODE_NAMES) == set(range(len(schema.MODE_CODES)))


@pytest.mark.parametrize(
    "column,bad",
    [
        ("steering", lambda v: v.astype(np.float64)),  # wrong dtype
        ("throttle", lambda v: np.where(np.arange(len(v)) == 3, np.float32(np.nan), v)),  # NaN label
        ("steering", lambda v: v + np.float32(1.5)),  # label outside [-1, 1]
        ("pose", lambda v: v[:, :2].copy()),  # wrong width
        ("speed_mps", lambda v: v[:-1].copy()),  # wrong length
        ("images", lambda v: v[:, :8].copy()),  # image height differs from car 0
        ("gate", lambda v: v.astype(np.uint8)),  # bool column as uint8
        ("mode", lambda v: np.full_like(v, 200)),  # unknown mode code
        ("segment", lambda v: v[::-1].copy() + np.arange(len(v), dtype=np.int32)[::-1]),  # decreasing
        ("time_s", lambda v: np.zeros_like(v)),  # time not increasing
        ("track", lambda v: np.full_like(v, np.inf)),  # infinity
    ],
)
def test_bad_car_column_is_named(episode, column, bad):
    cars, state, attrs = episode
    cars[1][column] = bad(cars[1][column])
    with pytest.raises(ValueError, match=f"'{column}'"):
        schema.validate_episode(cars, state, attrs)


def test_missing_and_unknown_columns(episode):
    cars, state, attrs = episode
    del cars[0]["executed_throttle"]
    with pytest.raises(ValueError, match="executed_throttle"):
        schema.validate_episode(cars, state, attrs)
    cars, state, attrs = synthetic_episode(np.random.default_rng(0), 0, 20, 16)
    cars[0]["steer"] = cars[0]["steering"]  # a renamed key must not slip through
    with pytest.raises(ValueError, match="steer"):
        schema.validate_episode(cars, state, attrs)


def test_bad_state_and_attrs(episode):
    cars, state, attrs = episode
    state["qpos"] = state["qpos"][:-2]
    with pytest.raises(ValueError, match="'qpos'"):
        schema.validate_episode(cars, state, attrs)
    cars, state, attrs = synthetic_episode(np.random.default_rng(0), 0, 20, 16)
    state["qvel"] = state["qvel"].astype(np.float32)
    with pytest.raises(ValueError, match="'qvel'"):
        schema.validate_episode(cars, state, attrs)
    cars, state, attrs = synthetic_episode(np.random.default_rng(0), 0, 20, 16)
    for key, value, match in [
        ("plan_item", None, "plan_item"),
        ("config", "x", "config"),
        ("seed", 1.5, "seed"),
        ("schema_version", 3, "set by the writer"),
        ("extra", object(), "extra"),
    ]:
        bad = dict(attrs)
        if value is None:
            del bad[key]
        else:
            bad[key] = value
        with pytest.raises(ValueError, match=match):
            schema.validate_episode(cars, state, bad)


def test_schema_md_documents_every_column_and_code():
    from pathlib import Path

    text = (Path(schema.__file__).parent / "SCHEMA.md").read_text()
    assert f"# Dataset schema (version {schema.SCHEMA_VERSION})" in text
    for col in schema.CAR_COLUMNS + schema.STATE_COLUMNS:
        assert f"| `{col.name}` | {col.dtype} |" in text, col.name
    for name, code in schema.MODE_CODES.items():
        assert f"| {code} | `{name}` |" in text, name

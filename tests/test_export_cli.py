"""`rc-testbed export` from the command line: both formats, and one line for every bad combination."""

import json
import subprocess
import sys

import pytest

from rc_testbed.data.synthetic import make_synthetic_dataset

pytest.importorskip("pyarrow", reason="export needs pip install -e '.[export]'")
pytest.importorskip("av", reason="export needs pip install -e '.[export]'")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_synthetic_dataset(tmp_path_factory.mktemp("cli") / "ds", episodes=2, frames=40, image_size=32)


def export(*args):
    return subprocess.run(
        [sys.executable, "-m", "rc_testbed", "export", "--no-progress", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_both_formats_from_the_command_line(dataset, tmp_path):
    out = export("--data", dataset, "--format", "lerobot", "--out", tmp_path / "lr", "--gated-only", "--context", "2")
    assert out.returncode == 0, out.stderr
    assert "LeRobot episodes" in out.stdout
    info = json.loads((tmp_path / "lr" / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 25 and info["total_episodes"] == 4
    out = export("--data", dataset, "--format", "tub", "--out", tmp_path / "tub")
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "tub" / "car0" / "manifest.json").is_file() and (tmp_path / "tub" / "car1").is_dir()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--format", "tub", "--lossless"], "options of --format lerobot"),
        (["--format", "lerobot", "--context", "3"], "needs --gated-only"),
        (["--format", "lerobot", "--context", "-1"], "--context"),
        (["--format", "tub", "--jpeg-quality", "0"], "--jpeg-quality"),
    ],
)
def test_bad_combinations_get_one_line_and_write_nothing(dataset, tmp_path, args, message):
    out = export("--data", dataset, "--out", tmp_path / "x", *args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
    assert not (tmp_path / "x").exists()


def test_not_a_dataset_and_a_used_output_folder_get_one_line(dataset, tmp_path):
    out = export("--data", tmp_path / "nothing", "--format", "tub", "--out", tmp_path / "x")
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1
    used = tmp_path / "used"
    used.mkdir()
    (used / "keep.txt").write_text("finished work")
    out = export("--data", dataset, "--format", "lerobot", "--out", used)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1
    assert (used / "keep.txt").read_text() == "finished work"


def test_train_reads_a_lerobot_export_back_from_the_command_line(dataset, tmp_path):
    out = export("--data", dataset, "--format", "lerobot", "--out", tmp_path / "lr", "--lossless")
    assert out.returncode == 0, out.stderr
    run = subprocess.run(
        [sys.executable, "-m", "rc_testbed", "train", "-q", "--data", str(tmp_path / "lr"), "--arch", "cnn2d"]
        + ["--epochs", "1", "--out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    # The export's episodes are the source dataset's: the same held-out episode ids.
    assert set(metrics["train_episodes"]) | set(metrics["val_episodes"]) == {0, 1}

import json

import cv2
import pytest

from rc_testbed.cli import main
from rc_testbed.data.synthetic import make_synthetic_dataset


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return make_synthetic_dataset(tmp_path_factory.mktemp("cli") / "ds", episodes=3, frames=40, image_size=32, seed=1)


@pytest.mark.slow
def test_train_resume_table1_and_saliency_commands(data_dir, tmp_path, capsys):
    run = tmp_path / "run"
    base = [
        "train",
        "--data",
        str(data_dir),
        "--arch",
        "cnn2d",
        "--out",
        str(run),
        "--device",
        "cpu",
        "--batch-size",
        "32",
    ]
    assert main(base + ["--epochs", "1"]) == 0
    assert main(base + ["--epochs", "1", "--resume"]) == 0  # finished run: resume only re-evaluates
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["arch"] == "cnn2d" and "r2_steering" in out

    table = tmp_path / "table"
    assert main(["table1", "--data", str(data_dir), "--out", str(table), "--epochs", "1", "--device", "cpu"]) == 0
    printed = capsys.readouterr().out
    assert "3D-CNN, 3 stacked" in printed and "| 98 | 92 |" in printed
    rows = json.loads((table / "table1.json").read_text())["rows"]
    assert [r["arch"] for r in rows] == ["cnn2d", "cnn3d", "lrcn"]
    assert len({r["val_windows"] for r in rows}) == 1  # all scored on the same frames
    assert (table / "table1.md").exists()

    sal = tmp_path / "sal"
    ckpts = [str(table / a / "best.pt") for a in ("cnn2d", "cnn3d", "lrcn")]
    assert main(["saliency", "--policy", *ckpts, "--data", str(data_dir), "--out", str(sal), "--frames", "2"]) == 0
    grid = cv2.imread(str(sal / "grid.png"))
    assert grid.shape == (2 * 32, 4 * 32, 3)  # 2 frames x (camera + 3 policies) at the stored size
    assert len(list(sal.glob("cnn3d_frame*.png"))) == 2

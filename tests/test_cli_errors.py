"""Bad input on the command line: a one-line error that says what to do, exit status 2, no traceback."""

from rc_testbed.cli import main


def test_missing_dataset_and_checkpoint_are_one_line_errors(tmp_path, capsys):
    assert main(["dagger", "--data", str(tmp_path / "nope"), "--policy", "x.pt"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rc-testbed dagger: error:") and "rc-testbed collect" in err and "Traceback" not in err

    # The suggested command is one that runs as written.
    assert main(["train", "--data", str(tmp_path / "nope"), "--arch", "cnn3d", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert f"rc-testbed collect --out {tmp_path / 'nope'}" in err and len(err.strip().splitlines()) == 1

    assert main(["evaluate", "--policy", str(tmp_path / "missing.pt"), "--task", "lane_keep",
                 "--out", str(tmp_path / "ev")]) == 2
    err = capsys.readouterr().err
    assert "neither 'expert' nor an existing checkpoint" in err and len(err.strip().splitlines()) == 1

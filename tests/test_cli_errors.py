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

    assert (
        main(
            ["evaluate", "--policy", str(tmp_path / "missing.pt"), "--task", "lane_keep", "--out", str(tmp_path / "ev")]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "neither 'expert' nor an existing checkpoint" in err and len(err.strip().splitlines()) == 1


def _one_line_error(capsys, command: str) -> str:
    err = capsys.readouterr().err
    assert err.startswith(f"rc-testbed {command}: error:") and len(err.strip().splitlines()) == 1, err
    return err


def test_task_kwargs_errors_are_one_line_and_list_the_valid_keys(tmp_path, capsys):
    out = str(tmp_path / "ev")
    base = ["evaluate", "--policy", "expert", "--task", "overtake_straight", "--out", out]
    assert main([*base, "--task-kwargs", '{"speed_ratoi": 0.6}']) == 2
    err = _one_line_error(capsys, "evaluate")
    assert "speed_ratoi" in err and "speed_ratio" in err and "valid" in err
    assert main([*base, "--task-kwargs", "{not json"]) == 2
    assert "not valid JSON" in _one_line_error(capsys, "evaluate")
    assert main([*base, "--task-kwargs", '{"randomization": "lighting"}']) == 2
    assert "appearance" in _one_line_error(capsys, "evaluate")  # the groups are listed
    assert main([*base, "--latency-ms", "-40"]) == 2
    assert "--latency-ms" in _one_line_error(capsys, "evaluate")
    assert main(["collect", "--out", str(tmp_path / "ds"), "--task-kwargs", '{"speed_ratio": 0.5}']) == 2
    # The paper plan has lane-keeping sessions, whose task has no speed_ratio: said before any work.
    assert "lane_keep" in _one_line_error(capsys, "collect")
    assert not (tmp_path / "ds").exists() and not (tmp_path / "ev").exists()


def test_every_command_defaults_to_the_paper_vehicle_interface():
    from rc_testbed.cli import build_parser
    from rc_testbed.collect.episode import CollectConfig
    from rc_testbed.deploy.evaluate import EvalConfig

    parser = build_parser()
    assert parser.parse_args(["evaluate", "--policy", "expert", "--out", "x"]).profile == "paper"
    assert parser.parse_args(["collect", "--out", "x"]).profile == "paper"
    assert CollectConfig().interface == "paper" and CollectConfig().randomization is True
    assert EvalConfig().interface == "paper"
    # DAgger drives under the dataset's own interface unless told otherwise.
    assert parser.parse_args(["dagger", "--data", "d", "--policy", "p"]).profile is None


def test_the_demo_collects_and_evaluates_under_the_paper_interface():
    from rc_testbed.pipeline.demo import DemoConfig, demo_collect_config, demo_eval_config

    collect = demo_collect_config(DemoConfig())
    assert collect.interface == "paper" and collect.randomization is True and collect.latency_ms is None
    evaluation = demo_eval_config(DemoConfig(), "overtake_corner")
    assert evaluation.interface == "paper" and evaluation.latency_ms is None

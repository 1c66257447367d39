"""Every command checks its numbers and paths up front: one `rc-testbed CMD: error:` line naming the flag, exit 2."""

import json
import os
import stat

import pytest

from rc_testbed.cli import main
from rc_testbed.data.synthetic import make_synthetic_dataset


def _one_line_error(capsys, command: str, *needles: str) -> str:
    captured = capsys.readouterr()
    err = captured.err
    assert err.startswith(f"rc-testbed {command}: error:"), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


def _refused(capsys, argv: list[str], *needles: str) -> str:
    assert main(argv) == 2, argv
    return _one_line_error(capsys, argv[0], *needles)


@pytest.fixture()
def text_file(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("not a checkpoint\n")
    return path


@pytest.fixture()
def driving_checkpoint(tmp_path):
    from rc_testbed.policy.checkpoint import save_checkpoint
    from rc_testbed.policy.config import PolicyConfig
    from rc_testbed.policy.models import build

    config = PolicyConfig(
        arch="cnn2d", n_frames=1, input_size=64, widths=(4, 4, 4, 4, 4), hidden=8, lstm_hidden=8, crop=(0, 1, 0, 1)
    )
    path = tmp_path / "driving.pt"
    save_checkpoint(path, build(config))
    return path


def test_train_names_the_bad_flag_for_numbers_device_init_and_out(tmp_path, capsys, monkeypatch, text_file):
    import torch

    base = ["train", "--data", str(tmp_path / "ds"), "--arch", "cnn2d", "--out", str(tmp_path / "run")]
    _refused(capsys, [*base, "--epochs", "0"], "--epochs")
    _refused(capsys, [*base, "--batch-size", "0"], "--batch-size")
    _refused(capsys, [*base, "--lr", "nan"], "--lr")
    _refused(capsys, [*base, "--lr", "0"], "--lr")
    _refused(capsys, [*base, "--lr", "inf"], "--lr")
    _refused(capsys, [*base, "--seed", "-1"], "--seed")
    _refused(capsys, [*base, "--seed", str(2**40)], "--seed")
    _refused(capsys, [*base, "--label-lead-frames", "99"], "--label-lead-frames")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    _refused(capsys, [*base, "--device", "cuda"], "--device", "--device cpu", "auto")
    # A text file as --init was an `IndexError: pop from empty list` traceback.
    _refused(capsys, [*base, "--init", str(text_file)], "--init", "not an rc_testbed policy checkpoint")
    _refused(capsys, [*base, "--init", str(tmp_path / "missing.pt")], "--init", "does not exist")
    _refused(capsys, [*base, "--resume", "--overwrite"], "--resume", "--overwrite")
    assert not (tmp_path / "run").exists()  # nothing was created on the way


def test_out_that_is_a_file_or_cannot_be_created_is_one_line_for_every_command(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    under_a_file = str(a_file / "sub")
    train = ["train", "--data", str(tmp_path / "ds"), "--arch", "cnn2d"]
    for out in (str(a_file), under_a_file):
        _refused(capsys, [*train, "--out", out], "--out")
        _refused(capsys, ["collect", "--out", out], "--out")
        _refused(capsys, ["dqn", "train", "--out", out, "--frames", "10"], "--out")
    _refused(capsys, ["dqn", "play", "--policy", "rule", "--video", str(a_file / "v.mp4")], "--video")
    _refused(capsys, ["dqn", "compare", "--json", str(tmp_path)], "--json")
    assert a_file.read_text() == "x"


def test_a_file_system_refusal_during_the_work_is_one_line_too(tmp_path, capsys, monkeypatch):
    import errno

    import rc_testbed.data

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system", str(tmp_path / "ds"))

    monkeypatch.setattr(rc_testbed.data, "summarize", read_only)
    _refused(capsys, ["summary", str(tmp_path / "ds")], "Read-only file system")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into read-only folders")
def test_out_under_a_read_only_folder_is_one_line(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        _refused(
            capsys,
            ["train", "--data", str(tmp_path / "ds"), "--arch", "cnn2d", "--out", str(locked / "run")],
            "--out",
            "not writable",
        )
        _refused(capsys, ["collect", "--out", str(locked / "ds")], "--out", "not writable")
    finally:
        locked.chmod(0o755)


def test_collect_checks_episodes_seconds_workers_seed_and_image_size(tmp_path, capsys):
    out = tmp_path / "ds"
    base = ["collect", "--out", str(out)]
    _refused(capsys, [*base, "--episodes", "0"], "--episodes")
    _refused(capsys, [*base, "--episodes", "214749"], "--episodes")  # a collection's share of indices (SCHEMA.md)
    _refused(capsys, [*base, "--episode-seconds", "0"], "--episode-seconds")
    _refused(capsys, [*base, "--episode-seconds", "nan"], "--episode-seconds")
    _refused(capsys, [*base, "--episode-seconds", "inf"], "--episode-seconds")
    _refused(capsys, [*base, "--workers", "0"], "--workers")
    _refused(capsys, [*base, "--seed", "-1"], "--seed")
    # episode seed = seed * 10000 + index must stay below the evaluation seeds (1000000+).
    _refused(capsys, [*base, "--seed", "100"], "--seed", "[0, 99]")
    _refused(capsys, [*base, "--image-size", "0"], "--image-size")
    _refused(capsys, [*base, "--image-size", "100000"], "--image-size")
    assert not out.exists()


def test_dagger_checks_round_beta_episodes_seconds_workers_and_policy(tmp_path, capsys, text_file):
    base = ["dagger", "--data", str(tmp_path / "ds"), "--policy", str(tmp_path / "p.pt")]
    _refused(capsys, [*base, "--round", "0"], "--round")
    _refused(capsys, [*base, "--round", "100"], "--round")
    _refused(capsys, [*base, "--beta", "1.5"], "--beta")
    _refused(capsys, [*base, "--beta", "-0.1"], "--beta")
    _refused(capsys, [*base, "--beta", "nan"], "--beta")
    _refused(capsys, [*base, "--episodes", "0"], "--episodes")
    _refused(capsys, [*base, "--episodes", "214749"], "--episodes")
    _refused(capsys, [*base, "--episode-seconds", "-1"], "--episode-seconds")
    _refused(capsys, [*base, "--workers", "0"], "--workers")
    _refused(
        capsys,
        ["dagger", "--data", str(tmp_path / "ds"), "--policy", str(text_file)],
        "--policy",
        "not an rc_testbed policy checkpoint",
    )


def test_dqn_commands_check_numbers_set_and_refuse_a_driving_checkpoint(
    tmp_path, capsys, text_file, driving_checkpoint
):
    # A driving policy was a KeyError traceback in DQNAgent.load.
    _refused(
        capsys,
        ["dqn", "play", "--policy", str(driving_checkpoint)],
        "--policy",
        "driving-policy",
        "rc-testbed dqn train",
    )
    _refused(capsys, ["dqn", "compare", "--policy", str(driving_checkpoint)], "--policy", "driving-policy")
    _refused(capsys, ["dqn", "play", "--policy", str(text_file)], "--policy", "not a DQN checkpoint")
    _refused(capsys, ["dqn", "play", "--policy", str(tmp_path / "missing.pt")], "--policy", "'rule'")
    _refused(capsys, ["dqn", "play", "--policy", "rule", "--episodes", "0"], "--episodes")
    _refused(capsys, ["dqn", "play", "--policy", "rule", "--seed", "-5"], "--seed")
    _refused(capsys, ["dqn", "play", "--policy", "rule", "--time-limit", "0"], "--time-limit")
    _refused(capsys, ["dqn", "play", "--policy", "rule", "--size", "0"], "--size")
    _refused(capsys, ["dqn", "compare", "--episodes", "0"], "--episodes")
    out = str(tmp_path / "dqn")
    _refused(capsys, ["dqn", "train", "--out", out, "--frames", "0"], "--frames")
    _refused(capsys, ["dqn", "train", "--out", out, "--hidden", "0"], "--hidden")
    _refused(capsys, ["dqn", "train", "--out", out, "--envs", "0"], "--envs")
    _refused(capsys, ["dqn", "train", "--out", out, "--noise", "-1"], "--noise")
    _refused(capsys, ["dqn", "train", "--out", out, "--set", "lr"], "--set", "KEY=JSON")
    _refused(capsys, ["dqn", "train", "--out", out, "--set", "lr=fast"], "--set", "not JSON")
    _refused(capsys, ["dqn", "train", "--out", out, "--set", "learning_rate=1e-3"], "--set", "'lr'")
    _refused(capsys, ["dqn", "train", "--out", out, "--set", "tau=5"], "--set", "tau")
    assert not (tmp_path / "dqn").exists()


def test_summary_errors_are_one_line_with_exit_status_2(tmp_path, capsys):
    _refused(capsys, ["summary", str(tmp_path / "missing")], "does not exist", "rc-testbed collect")
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    _refused(capsys, ["summary", str(a_file)], "is a file")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "dataset.json").write_text("{not json")
    _refused(capsys, ["summary", str(broken)], "dataset.json")
    ds = make_synthetic_dataset(tmp_path / "ds", episodes=1, frames=10, image_size=16)
    _refused(capsys, ["summary", str(ds), "--plot", str(tmp_path)], "--plot")
    _refused(capsys, ["summary", str(ds), "--plot", str(a_file / "h.png")], "--plot")


def test_the_other_commands_check_their_values_too(tmp_path, capsys, text_file):
    _refused(capsys, ["table1", "--data", str(tmp_path), "--out", str(tmp_path / "t"), "--epochs", "0"], "--epochs")
    _refused(capsys, ["table1", "--data", str(tmp_path), "--out", str(tmp_path / "t"), "--seed", "-1"], "--seed")
    _refused(
        capsys,
        ["saliency", "--policy", str(text_file), "--data", str(tmp_path), "--out", str(tmp_path / "s")],
        "--policy",
        "not an rc_testbed policy checkpoint",
    )
    _refused(
        capsys, ["saliency", "--policy", "x.pt", "--data", str(tmp_path), "--out", "s", "--frames", "0"], "--frames"
    )
    _refused(capsys, ["demo", "--out", str(tmp_path / "demo"), "--episodes", "1"], "--episodes")
    _refused(capsys, ["demo", "--out", str(tmp_path / "demo"), "--dagger-rounds", "-1"], "--dagger-rounds")
    _refused(capsys, ["demo", "--out", str(tmp_path / "demo"), "--trials", "0"], "--trials")
    _refused(capsys, ["bench", "--only", "warp_drive"], "--only", "physics")
    _refused(capsys, ["tasks", "--tag", "nope"], "--tag", "overtake")
    _refused(capsys, ["doctor", "--seconds", "0"], "--seconds")
    assert not (tmp_path / "t").exists() and not (tmp_path / "s").exists() and not (tmp_path / "demo").exists()


def test_train_refuses_an_existing_run_without_resume_and_overwrite_starts_again(tmp_path, capsys):
    from rc_testbed.policy.checkpoint import load_checkpoint

    data = make_synthetic_dataset(tmp_path / "ds", episodes=3, frames=20, image_size=16, seed=3)
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_text("a finished run's weights")
    (run / "metrics.json").write_text("{}")
    base = [
        "train",
        "--data",
        str(data),
        "--arch",
        "cnn2d",
        "--out",
        str(run),
        "--device",
        "cpu",
        "--epochs",
        "1",
        "--batch-size",
        "64",
        "--no-augment",
    ]
    _refused(capsys, base, "already holds", "--resume", "--overwrite")
    # --overwrite with a dataset that is not there keeps the old run.
    _refused(capsys, [*base[:2], str(tmp_path / "nope"), *base[3:], "--overwrite"], "does not exist")
    assert (run / "checkpoint.pt").read_text() == "a finished run's weights"

    assert main([*base, "--overwrite"]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["epochs"] == 1
    assert load_checkpoint(run / "checkpoint.pt")["epoch"] == 1  # a fresh run replaced the old files
    assert load_checkpoint(run / "best.pt")["epoch"] == 1
    assert json.loads((run / "metrics.json").read_text())["epochs"] == 1
    _refused(capsys, base, "already holds", "--resume")  # the new run is protected in turn


def test_episode_files_dataset_json_and_checkpoints_get_the_users_umask(tmp_path):
    from rc_testbed.data.writer import update_meta
    from rc_testbed.policy.checkpoint import save_checkpoint
    from rc_testbed.policy.config import PolicyConfig
    from rc_testbed.policy.models import build

    def mode(path):
        return stat.S_IMODE(path.stat().st_mode)

    old = os.umask(0o022)
    try:
        ds = make_synthetic_dataset(tmp_path / "ds", episodes=1, frames=10, image_size=16)
        episode = ds / "episodes" / "episode_000000.h5"
        assert mode(episode) == 0o644 and mode(ds / "dataset.json") == 0o644
        update_meta(ds, "note", "rewritten")  # the atomic rewrite keeps the mode too
        assert mode(ds / "dataset.json") == 0o644
        model = build(PolicyConfig(arch="cnn2d", n_frames=1, input_size=64, widths=(4, 4, 4, 4, 4), hidden=8))
        save_checkpoint(tmp_path / "c.pt", model)
        assert mode(tmp_path / "c.pt") == 0o644
        os.umask(0o027)
        other = make_synthetic_dataset(tmp_path / "ds2", episodes=1, frames=10, image_size=16)
        assert mode(other / "episodes" / "episode_000000.h5") == 0o640 and mode(other / "dataset.json") == 0o640
    finally:
        os.umask(old)
    assert not list((tmp_path / "ds").rglob(".tmp-*"))


def test_commands_that_do_not_resume_refuse_finished_output_unless_overwrite(tmp_path, capsys):
    dqn_run = tmp_path / "dqn"
    dqn_run.mkdir()
    (dqn_run / "final.pt").write_text("a trained agent")
    (dqn_run / "summary.json").write_text("{}")
    _refused(
        capsys,
        ["dqn", "train", "--out", str(dqn_run), "--frames", "10"],
        "already holds a DQN run",
        "final.pt",
        "--overwrite",
    )
    # --overwrite with a bad setting keeps the old run.
    _refused(
        capsys, ["dqn", "train", "--out", str(dqn_run), "--frames", "10", "--overwrite", "--set", "nope=1"], "nope"
    )
    assert (dqn_run / "final.pt").read_text() == "a trained agent"

    evaluation = tmp_path / "eval"
    evaluation.mkdir()
    (evaluation / "results.json").write_text('{"finished": true}')
    _refused(
        capsys,
        ["evaluate", "--policy", "expert", "--out", str(evaluation), "--trials", "1"],
        "already holds an evaluation",
        "results.json",
        "--overwrite",
    )
    _refused(
        capsys,
        [
            "evaluate",
            "--policy",
            "expert",
            "--out",
            str(evaluation),
            "--trials",
            "1",
            "--overwrite",
            "--task-kwargs",
            '{"nope": 1}',
        ],
        "nope",
    )
    assert json.loads((evaluation / "results.json").read_text()) == {"finished": True}

    table = tmp_path / "table"
    (table / "cnn3d").mkdir(parents=True)
    (table / "cnn3d" / "best.pt").write_text("an hour of training")
    data = make_synthetic_dataset(tmp_path / "ds", episodes=3, frames=20, image_size=16, seed=3)
    _refused(
        capsys,
        ["table1", "--data", str(data), "--out", str(table), "--epochs", "1"],
        "already holds a Table I run",
        "cnn3d/best.pt",
        "--overwrite",
    )
    _refused(capsys, ["table1", "--data", str(tmp_path / "nope"), "--out", str(table), "--overwrite"], "nope")
    assert (table / "cnn3d" / "best.pt").read_text() == "an hour of training"

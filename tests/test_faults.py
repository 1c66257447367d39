"""Fault injection: kills at seeded random moments, a full disk, two writers, damaged files.

Each test asserts what a user relies on: finished work is intact, a resumed command
finishes the job, and an error is one `rc-testbed CMD: error:` line, never a traceback.
The commands run as real processes (`python -m rc_testbed ...`), as a user's would.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from rc_testbed.data import open_dataset, read_episode
from rc_testbed.data.synthetic import make_synthetic_dataset
from rc_testbed.data.writer import finished_episodes

RC = [sys.executable, "-m", "rc_testbed"]
COLLECT = [
    "collect",
    "--episodes",
    "3",
    "--episode-seconds",
    "1.6",
    "--seed",
    "7",
    "--plan",
    "laps",
    "--no-progress",
    "--image-size",
    "64",
]
TRAIN = ["train", "--arch", "cnn2d", "--device", "cpu", "--batch-size", "32", "--no-augment"]


def _start(args, **kwargs) -> subprocess.Popen:
    # Own process group: a SIGINT to it is what Ctrl-C in a terminal sends.
    return subprocess.Popen(
        [*RC, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        # A terminal's Ctrl-C: a test run started in the background (`cmd &` in a script) inherits
        # SIGINT ignored, and Python then never raises KeyboardInterrupt.
        preexec_fn=_default_sigint,
        **kwargs,
    )


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _run(args, timeout=600) -> subprocess.CompletedProcess:
    return subprocess.run([*RC, *args], capture_output=True, text=True, timeout=timeout)


def _wait_for(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def _children(pid: int) -> set[int]:
    """PIDs whose parent is `pid` (Linux /proc)."""
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.add(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _assert_one_line_error(stderr: str, command: str, *needles: str) -> str:
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if line.startswith(f"rc-testbed {command}: error: ")]
    assert len(lines) == 1, stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _sigkill_parent_while_workers_record(process: subprocess.Popen, seed: int) -> None:
    """SIGKILL a command at a seeded moment once its two workers run; assert they end quietly."""
    _wait_for(lambda: len(_children(process.pid)) >= 2, 120, "the workers")
    workers = _children(process.pid)
    time.sleep(random.Random(seed).uniform(0.5, 4.0))
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    _wait_for(lambda: not any(_alive(w) for w in workers), 20, "the orphaned workers to end")
    # Anything the workers print after the parent died would land here: no BrokenPipe tracebacks.
    assert "Traceback" not in process.stderr.read()


def _no_temporaries(folder: Path) -> None:
    leftovers = [p for p in folder.rglob(".tmp-*")]
    assert not leftovers, leftovers


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.parametrize("seed", [11])
def test_sigkill_of_collect_ends_its_workers_quietly_and_a_rerun_finishes(tmp_path, seed):
    out = tmp_path / "ds"
    _sigkill_parent_while_workers_record(_start([*COLLECT, "--out", str(out), "--workers", "2"]), seed)
    done = finished_episodes(out)
    for index in done:
        read_episode(out / "episodes" / f"episode_{index:06d}.h5")
    rerun = _run([*COLLECT, "--out", str(out), "--workers", "2"])
    assert rerun.returncode == 0, rerun.stderr
    assert finished_episodes(out) == {0, 1, 2}
    _no_temporaries(out)


@pytest.mark.slow
@pytest.mark.render
def test_ctrl_c_of_collect_keeps_finished_episodes_and_prints_no_traceback(tmp_path):
    out = tmp_path / "ds"
    # A job of minutes (40 x 8 s, as the lock test's): when the first episode is on disk most of it
    # is still to run, so only the Ctrl-C can end it.
    long_collection = [*COLLECT[:2], "40", COLLECT[3], "8", *COLLECT[5:], "--out", str(out), "--workers", "2"]
    process = _start(long_collection)
    _wait_for(lambda: len(finished_episodes(out)) >= 1, 180, "a first finished episode")
    os.killpg(process.pid, signal.SIGINT)
    try:
        _, stderr = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        raise AssertionError("collect was still running 60 s after a Ctrl-C") from None
    kept = finished_episodes(out)
    assert process.returncode == 130, (len(kept), stderr)
    assert len(kept) < 40, "the job finished before the Ctrl-C: it tested nothing"
    assert "Traceback" not in stderr, stderr
    assert "finished" in stderr and "kept" in stderr
    for index in finished_episodes(out):
        read_episode(out / "episodes" / f"episode_{index:06d}.h5")


def test_a_ctrl_c_after_the_command_returned_ends_quietly_with_its_status():
    """A Ctrl-C during teardown (a worker pool's finalizer) once the work is done: no traceback."""
    code = (
        "import os, signal, sys; import rc_testbed.cli as cli; cli.main = lambda: 0; status = cli.run(); "
        "os.kill(os.getpid(), signal.SIGINT); print('after the signal'); sys.exit(status)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "after the signal" in result.stdout, result.stderr
    assert "KeyboardInterrupt" not in result.stderr


@pytest.mark.slow
@pytest.mark.render
def test_a_second_writer_on_one_dataset_is_refused_with_the_holders_pid(tmp_path):
    out = tmp_path / "ds"
    # Long enough (40 x 8 s) that the faster simulator cannot finish it while the second starts.
    long_collection = [*COLLECT[:2], "40", COLLECT[3], "8", *COLLECT[5:], "--out", str(out)]
    first = _start(long_collection)
    lock = out / ".writer.lock"
    _wait_for(lambda: lock.exists() and lock.read_text().strip() == str(first.pid), 120, "the first writer's lock")
    second = _run([*COLLECT, "--out", str(out)])
    assert first.poll() is None, "the first collection ended before the second was refused: make it longer"
    assert second.returncode == 2
    _assert_one_line_error(second.stderr, "collect", f"being written by process {first.pid}")
    os.killpg(first.pid, signal.SIGINT)
    _, first_stderr = first.communicate(timeout=120)
    assert first.returncode == 130, first_stderr[-2000:]
    done = finished_episodes(out)
    for index in done:
        read_episode(out / "episodes" / f"episode_{index:06d}.h5")
    # The lock went with its holder: the next writer gets in (and meets the config check).
    other = _run([*long_collection, "--image-size", "32"])
    _assert_one_line_error(other.stderr, "collect", "image_size: 64 here, 32 asked")
    assert finished_episodes(out) == done


def _small_tmpfs(tmp_path: Path) -> Path:
    """A private, size-limited tmpfs (root only: a mount namespace of this test's own)."""
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to mount a small tmpfs")
    return tmp_path / "small"


def _in_small_tmpfs(mount: Path, size: str, args: list[str]) -> subprocess.CompletedProcess:
    mount.mkdir(exist_ok=True)
    command = " ".join(
        [
            f"mount -t tmpfs -o size={size} tmpfs {mount} &&",
            *[_quote(a) for a in [*RC, *args]],
            "; status=$?;",
            f"ls -aR {mount} > {mount}.listing; exit $status",
        ]
    )
    return subprocess.run(["unshare", "-m", "sh", "-c", command], capture_output=True, text=True, timeout=600)


def _quote(arg: str) -> str:
    return "'" + arg.replace("'", "'\\''") + "'"


@pytest.mark.slow
@pytest.mark.render
def test_a_full_disk_is_one_clear_line_and_leaves_no_temporary(tmp_path):
    mount = _small_tmpfs(tmp_path)
    result = _in_small_tmpfs(mount, "3m", [*COLLECT, "--out", str(mount / "ds"), "--image-size", "160"])
    assert result.returncode == 2, result.stderr
    _assert_one_line_error(result.stderr, "collect", "no space left", "run the same command again")
    listing = Path(f"{mount}.listing").read_text()
    assert ".tmp-" not in listing and "dataset.json" in listing

    data = make_synthetic_dataset(tmp_path / "synthetic", episodes=3, frames=30, image_size=64, seed=1)
    result = _in_small_tmpfs(
        mount, "300k", [*TRAIN, "--data", str(data), "--out", str(mount / "run"), "--epochs", "1", "--arch", "cnn3d"]
    )
    assert result.returncode == 2, result.stderr
    _assert_one_line_error(result.stderr, "train", "no space left")
    assert ".tmp-" not in Path(f"{mount}.listing").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3])
def test_sigkill_during_training_keeps_the_last_checkpoint_and_resume_finishes(tmp_path, seed):
    data = make_synthetic_dataset(tmp_path / "ds", episodes=4, frames=60, image_size=32, seed=2)
    run = tmp_path / "run"
    args = [*TRAIN, "--data", str(data), "--out", str(run), "--epochs", "6"]
    process = _start(args)
    _wait_for(lambda: (run / "checkpoint.pt").exists(), 300, "a first checkpoint")
    time.sleep(random.Random(seed).uniform(0.0, 2.0))
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    from rc_testbed.policy.checkpoint import load_checkpoint

    saved = load_checkpoint(run / "checkpoint.pt")  # whole, whenever the kill came
    assert 1 <= saved["epoch"] <= 6
    refused = _run(args)
    _assert_one_line_error(refused.stderr, "train", "--resume")
    resumed = _run([*args, "--resume"])
    assert resumed.returncode == 0, resumed.stderr
    assert load_checkpoint(run / "checkpoint.pt")["epoch"] == 6
    _no_temporaries(run)


@pytest.mark.slow
@pytest.mark.render
def test_sigkill_during_evaluation_leaves_no_half_results(tmp_path):
    out = tmp_path / "eval"
    args = [
        "evaluate",
        "--policy",
        "expert",
        "--task",
        "lane_keep",
        "--trials",
        "2",
        "--trial-seconds",
        "2",
        "--out",
        str(out),
        "--no-video",
        "--no-progress",
    ]
    process = _start(args)
    time.sleep(random.Random(5).uniform(3.0, 8.0))
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    if (out / "results.json").exists():
        json.loads((out / "results.json").read_text())  # complete or absent, never half
    _no_temporaries(out) if out.exists() else None
    again = _run([*args, "--overwrite"])
    assert again.returncode == 0, again.stderr
    assert json.loads((out / "results.json").read_text())["trials"] == 2


def _flip_one_byte_of(path: Path, column: str, at: int) -> None:
    """Flip one byte inside a column's stored bytes, below h5py (as a bad disk or copy would)."""
    with h5py.File(path, "r") as f:
        offset = f[column].id.get_offset()
        size = f[column].id.get_storage_size()
    assert offset is not None, f"{column} is not stored contiguously"
    with open(path, "r+b") as raw:
        raw.seek(offset + at % size)
        byte = raw.read(1)
        raw.seek(offset + at % size)
        raw.write(bytes([byte[0] ^ 0x10]))


@pytest.mark.parametrize("column", ["cars/car0/steering", "cars/car1/throttle", "state/qpos"])
def test_a_flipped_bit_in_labels_or_state_is_found_and_named(tmp_path, capsys, column):
    from rc_testbed.cli import main

    data = make_synthetic_dataset(tmp_path / "ds", episodes=3, frames=40, image_size=16, seed=4)
    assert main(["verify", str(data)]) == 0
    damaged = data / "episodes" / "episode_000001.h5"
    _flip_one_byte_of(damaged, column, at=random.Random(column).randrange(1 << 20))
    assert main(["verify", str(data)]) == 2
    captured = capsys.readouterr()
    assert f"DAMAGED episode_000001.h5: ChecksumMismatch: column '/{column}' fails its checksum" in captured.out
    assert "episode_000000.h5" not in captured.out and "episode_000002.h5" not in captured.out
    line = captured.err.strip().splitlines()[-1]
    assert line.startswith("rc-testbed verify: error: 1 of 3 episode files") and "episode_000001.h5" in line
    if column.startswith("state/"):
        return  # the training reader never loads the scene state; verify (above) is what checks it
    with pytest.raises(Exception, match="episode_000001.h5.*fails its checksum"):
        open_dataset(data)
    # Training on it is one line too, and names the file.
    assert main([*TRAIN, "--data", str(data), "--out", str(tmp_path / "run"), "--epochs", "1"]) == 2
    assert "episode_000001.h5" in capsys.readouterr().err


def test_a_truncated_or_garbage_episode_is_named_and_the_rest_still_verify(tmp_path, capsys):
    from rc_testbed.cli import main

    data = make_synthetic_dataset(tmp_path / "ds", episodes=3, frames=40, image_size=16, seed=4)
    first = data / "episodes" / "episode_000000.h5"
    first.write_bytes(first.read_bytes()[: first.stat().st_size // 2])
    (data / "episodes" / "episode_000002.h5").write_bytes(np.random.default_rng(0).bytes(4096))
    assert main(["verify", str(data)]) == 2
    out = capsys.readouterr().out
    assert "DAMAGED episode_000000.h5" in out and "DAMAGED episode_000002.h5" in out
    assert "episode_000001.h5" not in out


def test_old_schema_version_1_datasets_still_read_and_verify_says_they_have_no_checksums(tmp_path, capsys):
    from rc_testbed.cli import main

    data = make_synthetic_dataset(tmp_path / "ds", episodes=2, frames=20, image_size=16, seed=4)
    # Make it what rc_testbed 0.2.0 wrote: version 1, no checksum attributes.
    meta = json.loads((data / "dataset.json").read_text())
    meta["schema_version"] = 1
    (data / "dataset.json").write_text(json.dumps(meta))
    for path in (data / "episodes").glob("*.h5"):
        with h5py.File(path, "r+") as f:
            f.attrs["schema_version"] = 1
            f.visititems(lambda name, item: item.attrs.__delitem__("sha256") if "sha256" in item.attrs else None)
    assert len(open_dataset(data).labels) == 2 * 2 * 20
    assert main(["verify", str(data)]) == 0
    assert "2 of them schema version 1, without checksums" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.parametrize("seed", [17])
def test_sigkill_during_a_dagger_round_keeps_its_finished_episodes_and_a_rerun_finishes(tmp_path, seed):
    import torch

    from rc_testbed.data.episodes import dagger_episode_index
    from rc_testbed.policy.checkpoint import save_checkpoint
    from rc_testbed.policy.config import PolicyConfig
    from rc_testbed.policy.models import build

    out = tmp_path / "ds"
    collected = _run([*COLLECT[:2], "2", *COLLECT[3:], "--out", str(out)])
    assert collected.returncode == 0, collected.stderr
    torch.manual_seed(0)
    learner = tmp_path / "learner.pt"
    save_checkpoint(learner, build(PolicyConfig(arch="cnn3d")), epoch=1)  # untrained: a poor driver
    dagger = [
        "dagger",
        "--data",
        str(out),
        "--policy",
        str(learner),
        "--round",
        "1",
        "--episodes",
        "4",
        "--episode-seconds",
        "1.2",
        "--workers",
        "2",
        "--no-progress",
    ]
    _sigkill_parent_while_workers_record(_start(dagger), seed)
    for index in finished_episodes(out):
        read_episode(out / "episodes" / f"episode_{index:06d}.h5")
    rerun = _run(dagger)
    assert rerun.returncode == 0, rerun.stderr
    assert finished_episodes(out) == {0, 1} | {dagger_episode_index(1, k) for k in range(4)}
    _no_temporaries(out)


@pytest.mark.slow
@pytest.mark.render
def test_asking_collect_for_more_episodes_grows_the_dataset_and_keeps_what_was_there(tmp_path):
    out = tmp_path / "ds"
    first = _run([*COLLECT[:2], "2", *COLLECT[3:], "--out", str(out)])
    assert first.returncode == 0, first.stderr
    kept = {i: (out / "episodes" / f"episode_{i:06d}.h5").stat().st_mtime_ns for i in (0, 1)}
    grown = _run([*COLLECT, "--out", str(out)])
    assert grown.returncode == 0, grown.stderr
    assert finished_episodes(out) == {0, 1, 2}
    assert json.loads((out / "dataset.json").read_text())["config"]["episodes"] == 3
    for index, mtime in kept.items():  # recorded once, never again
        assert (out / "episodes" / f"episode_{index:06d}.h5").stat().st_mtime_ns == mtime

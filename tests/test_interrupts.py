"""A Ctrl-C ends the command even when Python swallows its KeyboardInterrupt in a destructor.

Python raises the KeyboardInterrupt wherever the main thread is when SIGINT arrives;
inside `__del__` it is printed as "Exception ignored" and dropped. CI once saw a
Ctrl-C'd collection run every remaining episode and exit 0 that way.
"""

from __future__ import annotations

import os
import signal
import time

import pytest

from rc_testbed import interrupts
from rc_testbed.backends import Backend, run_jobs


class _SignalsWhileCollected:
    """Sends this process SIGINT from its own destructor, the way a GL context freed mid-episode can receive one."""

    def __del__(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1.0)  # the handler runs (and raises) inside this sleep, in the destructor


def _episode(job, shared):
    if job == 1:
        _SignalsWhileCollected()  # collected at once: its destructor runs inside this job
    return job


@pytest.fixture
def python_ctrl_c():
    """Python's own SIGINT handler for the test (a suite started with `&` inherits SIGINT ignored)."""
    before = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    interrupts.uninstall()
    signal.signal(signal.SIGINT, before)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the dropped interrupt, on purpose
def test_python_alone_drops_a_ctrl_c_that_arrives_in_a_destructor(python_ctrl_c):
    # The premise: without the command line's handler every job runs, Ctrl-C or not.
    assert list(run_jobs(_episode, range(5), Backend(workers=1))) == [0, 1, 2, 3, 4]


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the dropped interrupt, on purpose
def test_a_swallowed_ctrl_c_ends_the_jobs_after_the_one_it_arrived_in(python_ctrl_c):
    assert interrupts.install()
    kept = []
    with pytest.raises(KeyboardInterrupt):
        for result in run_jobs(_episode, range(5), Backend(workers=1)):
            kept.append(result)
    assert kept == [0, 1], "the job the Ctrl-C arrived in is finished work: the caller gets it"
    assert interrupts.requested()


def test_a_remembered_ctrl_c_stops_jobs_before_the_first_starts(python_ctrl_c):
    assert interrupts.install()
    with pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
    started = []
    with pytest.raises(KeyboardInterrupt):
        list(run_jobs(lambda job, shared: started.append(job), range(3), Backend(workers=1)))
    assert started == []


def test_uninstall_forgets_the_request_and_gives_python_its_handler_back(python_ctrl_c):
    assert interrupts.install()
    with pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
    interrupts.uninstall()
    assert not interrupts.requested()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    interrupts.raise_if_requested()  # nothing pending: no exception


def test_a_process_that_ignores_ctrl_c_keeps_ignoring_it():
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        assert not interrupts.install()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)


def test_a_nested_command_leaves_the_outer_commands_handler_in_place(python_ctrl_c):
    assert interrupts.install()
    assert not interrupts.install(), "already handled: the inner call must not uninstall on return"
    assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler


@pytest.mark.render
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_collect_keeps_the_episode_a_swallowed_ctrl_c_arrived_in_and_records_no_more(
    python_ctrl_c, monkeypatch, tmp_path, capsys
):
    from rc_testbed.cli import main
    from rc_testbed.collect import runner
    from rc_testbed.data.writer import finished_episodes

    record = runner._record

    def record_then_signal(job, shared):
        episode = record(job, shared)
        if job[2] == 0:
            _SignalsWhileCollected()
        return episode

    monkeypatch.setattr(runner, "_record", record_then_signal)
    out = tmp_path / "ds"
    args = ["collect", "--episodes", "3", "--episode-seconds", "0.4", "--plan", "laps", "--image-size", "32"]
    status = main([*args, "--no-progress", "--out", str(out)])
    assert status == 130, capsys.readouterr().err
    assert finished_episodes(out) == {0}
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler, "the command gave Python its handler back"


@pytest.mark.parametrize("exporter", ["tub", "lerobot"])
def test_an_export_stops_at_the_next_episode_after_a_swallowed_ctrl_c_and_leaves_nothing(
    exporter, monkeypatch, tmp_path
):
    from rc_testbed.data.synthetic import make_synthetic_dataset

    if exporter == "lerobot":
        pytest.importorskip("pyarrow")
        pytest.importorskip("av")
        from rc_testbed.export.lerobot import export_lerobot as export
    else:
        from rc_testbed.export.tub import export_tub as export
    source = make_synthetic_dataset(tmp_path / "ds", episodes=3, frames=20, image_size=32, seed=0)
    seen: list[str] = []

    def swallowed_during_the_second(name: str) -> None:
        seen.append(name)
        if len(seen) == 2:
            monkeypatch.setattr(interrupts, "_requested", True)  # as the handler leaves it

    with pytest.raises(KeyboardInterrupt):
        export(source, tmp_path / "out", progress=swallowed_during_the_second)
    assert seen == ["episode_000000.h5", "episode_000001.h5"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"], "no export, finished-looking or temporary"


def test_training_stops_at_the_next_batch_after_a_swallowed_ctrl_c_and_keeps_its_finished_epoch(monkeypatch, tmp_path):
    from rc_testbed.data.synthetic import make_synthetic_dataset
    from rc_testbed.policy import PolicyConfig, TrainConfig
    from rc_testbed.policy import train as training
    from rc_testbed.policy.checkpoint import load_checkpoint

    data = make_synthetic_dataset(tmp_path / "ds", episodes=3, frames=40, image_size=32, seed=0)
    policy = PolicyConfig(arch="cnn2d", n_frames=1, input_size=64, widths=(4, 4, 4, 4, 4), hidden=8, crop=(0, 1, 0, 1))
    config = TrainConfig(policy=policy, epochs=3, batch_size=16, augment=False)
    lr_at, steps = training.lr_at, []

    def swallowed_in_the_first_batch_of_epoch_two(step, total, *args):
        # The learning rate is looked up once per batch: a hook into the loop without changing it.
        steps.append(step)
        if step == total // config.epochs:
            monkeypatch.setattr(interrupts, "_requested", True)  # as the handler leaves it
        return lr_at(step, total, *args)

    monkeypatch.setattr(training, "lr_at", swallowed_in_the_first_batch_of_epoch_two)
    with pytest.raises(KeyboardInterrupt):
        training.train(config, data, tmp_path / "run", device="cpu", verbose=False)
    per_epoch = len(steps) - 1
    assert per_epoch > 0 and steps == list(range(per_epoch + 1)), "no batch after the one the Ctrl-C arrived in"
    assert load_checkpoint(tmp_path / "run" / "checkpoint.pt")["epoch"] == 1, "the finished epoch is kept"


def _bench_areas(monkeypatch, first_area_run, second_area_run):
    """`rc-testbed bench --only export fisheye` with both areas' `run` replaced."""
    from rc_testbed.bench import export, fisheye

    monkeypatch.setattr(export, "run", first_area_run)
    monkeypatch.setattr(fisheye, "run", second_area_run)
    return ["bench", "--only", "export", "fisheye"]


def test_a_ctrl_c_in_a_bench_area_prints_the_finished_areas_figures(python_ctrl_c, monkeypatch, capsys):
    from rc_testbed.bench import Figure
    from rc_testbed.cli import main

    def interrupted(quick=False):
        raise KeyboardInterrupt

    args = _bench_areas(
        monkeypatch, lambda quick=False: [Figure("export.made_up_rate", 12.5, "episodes/s")], interrupted
    )
    assert main(args) == 130
    out = capsys.readouterr()
    assert "export.made_up_rate" in out.out, out
    assert "interrupted" in out.err


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the dropped interrupt, on purpose
def test_a_swallowed_ctrl_c_stops_the_bench_after_the_area_it_arrived_in(python_ctrl_c, monkeypatch, capsys):
    from rc_testbed.bench import Figure
    from rc_testbed.cli import main

    ran = []

    def first(quick=False):
        _SignalsWhileCollected()  # a renderer freed mid-area can take the Ctrl-C this way
        return [Figure("export.made_up_rate", 12.5, "episodes/s")]

    def second(quick=False):
        ran.append("fisheye")
        return []

    assert main([*_bench_areas(monkeypatch, first, second), "--json"]) == 130
    assert ran == [], "the bench went on to the next area after the Ctrl-C"
    assert '"export.made_up_rate"' in capsys.readouterr().out

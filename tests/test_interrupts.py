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

"""Where jobs run (rc_testbed.backends): local processes, the shared value, shipped files, bad settings."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from rc_testbed.backends import Backend, ShippedFile, run_jobs
from rc_testbed.data import open_dataset
from rc_testbed.errors import ConfigError


def _square_with_pid(job, shared):
    return job, job * job, shared, os.getpid()


def test_local_backend_runs_every_job_once_with_the_shared_value():
    for backend in (Backend(workers=1), Backend(workers=2)):
        results = list(run_jobs(_square_with_pid, range(6), backend, shared={"policy": b"x" * 10}))
        assert sorted(r[0] for r in results) == list(range(6))
        assert all(r[1] == r[0] ** 2 and r[2] == {"policy": b"x" * 10} for r in results)
        pids = {r[3] for r in results}
        if backend.workers == 1:
            assert pids == {os.getpid()}  # one worker: in this process, no pool
        else:
            assert os.getpid() not in pids


def test_no_jobs_start_nothing():
    assert list(run_jobs(_square_with_pid, [], Backend(kind="ray", workers=4))) == []


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"kind": "slurm"}, "backend must be one of"),
        ({"workers": 0}, "workers must be >= 1"),
        ({"ray_address": "127.0.0.1:6379"}, "need --backend ray"),
        ({"kind": "ray", "gpus_per_task": -1}, "gpus per task"),
    ],
)
def test_bad_backend_settings_are_refused(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        Backend(**kwargs)


def test_shipped_file_is_the_original_where_it_exists_and_a_copy_under_the_same_name_elsewhere(tmp_path):
    run = tmp_path / "my_run"
    run.mkdir()
    original = run / "best.pt"
    original.write_bytes(b"weights" * 1000)
    shipped = ShippedFile.read(original)
    assert shipped.local_path() == original
    original.write_bytes(b"retrained")  # another file now: the shipped bytes win
    copy = shipped.local_path()
    assert copy != original and copy.read_bytes() == b"weights" * 1000
    assert (copy.parent.name, copy.name) == ("my_run", "best.pt")  # names derived from parent/name agree
    original.unlink()  # a node that never had it
    assert shipped.local_path() == copy


def test_ray_backend_without_ray_installed_says_how_to_install(tmp_path):
    shadow = tmp_path / "no_ray"
    (shadow / "ray").mkdir(parents=True)
    (shadow / "ray" / "__init__.py").write_text("raise ImportError('No module named ray')\n")
    env = {**os.environ, "PYTHONPATH": f"{shadow}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    done = subprocess.run(
        [sys.executable, "-m", "rc_testbed", "collect", "--out", str(tmp_path / "ds"), "--backend", "ray"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs Ray" in lines[0] and 'pip install -e ".[ray]"' in lines[0]
    assert not (tmp_path / "ds").exists()  # refused before anything was made


def test_ray_options_without_the_ray_backend_are_refused(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "rc_testbed", "evaluate", "--policy", "expert", "--out", str(tmp_path / "e")]
        + ["--ray-address", "127.0.0.1:1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and "need --backend ray" in done.stderr
    assert not Path(tmp_path / "e" / "results.json").exists()


@pytest.mark.slow
def test_a_pool_of_network_workers_that_are_recycled_finishes(tmp_path):
    """A DAgger round of 20 episodes on 2 workers: each worker is replaced after
    LOCAL_MAX_TASKS_PER_CHILD episodes by the pool's helper thread. The kernel's parent-death
    signal fires when that thread ends; as SIGTERM it killed idle replacements (torch loaded)
    holding the pool's queue lock, and the command then hung forever after its last job (a
    network evaluation so recycled hung 3 runs out of 3)."""
    from rc_testbed.backends import LOCAL_MAX_TASKS_PER_CHILD
    from rc_testbed.paths import SHIPPED_POLICY

    data = tmp_path / "ds"
    rc = [sys.executable, "-m", "rc_testbed"]
    base = ["--episode-seconds", "0.4", "--plan", "laps", "--no-progress", "-q"]
    collected = subprocess.run([*rc, "collect", "--out", str(data), "--episodes", "2", *base], capture_output=True)
    assert collected.returncode == 0, collected.stderr
    episodes = str(2 * LOCAL_MAX_TASKS_PER_CHILD + 4)
    done = subprocess.run(
        [*rc, "dagger", "--data", str(data), "--policy", str(SHIPPED_POLICY), "--episodes", episodes, *base]
        + ["--workers", "2"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert len(open_dataset(data, load_images=False).episodes) == 2 + int(episodes)


def test_the_ray_address_comes_from_the_flag_then_ray_address_else_a_local_instance(monkeypatch):
    from rc_testbed.backends import ray_address

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert ray_address(Backend(kind="ray")) is None  # a local instance on 127.0.0.1
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.5:6379")
    assert ray_address(Backend(kind="ray")) == "10.0.0.5:6379"
    assert ray_address(Backend(kind="ray", ray_address="head:6379")) == "head:6379"
    monkeypatch.setenv("RAY_ADDRESS", "")
    assert ray_address(Backend(kind="ray")) is None

"""Run a shell script inside a network namespace that holds only `lo`, bounded in time.

Everything the tests start with Ray (a local instance, a head and a second node) binds
and connects inside that namespace, so nothing can reach or be reached from any other
address. Needs root (`unshare -n`), as on the project's machines and CI; elsewhere the
tests that use it are skipped with that reason.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
# The same interpreter and scripts as the test run (the venv's `ray` and `rc-testbed`).
BIN = Path(sys.executable).parent

PRELUDE = f"""\
set -eu
ip link set lo up
export PATH="{BIN}:$PATH" RAY_USAGE_STATS_ENABLED=0 RAY_ADDRESS=
RC="{sys.executable} -m rc_testbed"
episodes_in() {{ ls "$1/episodes" 2>/dev/null | grep -c '^episode_' || true; }}
wait_for_episodes() {{  # DIR N: wait (at most 2 min) until DIR holds N finished episodes
    for i in $(seq 1200); do [ "$(episodes_in "$1")" -ge "$2" ] && return 0; sleep 0.1; done; return 1
}}
"""


@functools.cache
def namespace_problem() -> str | None:
    """Why a loopback-only namespace cannot be made here (None when it can)."""
    try:
        done = subprocess.run(
            ["unshare", "-n", "sh", "-c", "ip link set lo up"], capture_output=True, text=True, timeout=30
        )
    except (OSError, subprocess.TimeoutExpired) as err:
        return f"unshare -n unavailable ({err})"
    if done.returncode != 0:
        return f"cannot create a network namespace (unshare -n: {done.stderr.strip() or done.returncode}); needs root"
    return None


def require_ray() -> None:
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install -e '.[ray]'")
    if (problem := namespace_problem()) is not None:
        pytest.skip(problem)


def run(script: str, timeout_s: float, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """`script` (bash) in a fresh loopback-only namespace; killed after `timeout_s`."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run(
        ["timeout", "--kill-after=10", str(int(timeout_s)), "unshare", "-n", "bash", "-c", PRELUDE + script],
        capture_output=True,
        text=True,
        cwd=cwd or REPO,
        env=env,
        timeout=timeout_s + 30,
    )


def explain(done: subprocess.CompletedProcess) -> str:
    return f"exit {done.returncode}\nstdout:\n{done.stdout[-4000:]}\nstderr:\n{done.stderr[-4000:]}"

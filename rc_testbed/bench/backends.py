"""Ray against the local backend: the cost per episode of running it as a Ray task, and two-worker throughput.

The same collection (lane-keeping laps of 8 s simulated time, one 160 px fisheye) runs on
the local backend and on Ray, in one child process:

- per-episode overhead: one worker each (local: in the process; Ray: one task at a
  time on a warm local instance), (Ray wall - local wall) / local wall;
- throughput: two workers each (local: a fresh spawn pool, as every command starts
  one; Ray: a warm local instance, then a two-node cluster of one CPU each on
  loopback), episodes/s as a ratio of the local backend's;
- start-up: a local Ray instance started and its first (tiny) job run.

Network rule: the child runs in a network namespace holding only `lo` when this
process may create one (root, `unshare -n`), else with every Ray address pinned to
127.0.0.1; usage statistics are off either way. The figures' notes say which.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rc_testbed.backends import Backend, session
from rc_testbed.bench import Figure
from rc_testbed.collect.episode import CollectConfig
from rc_testbed.collect.runner import collect

logger = logging.getLogger(__name__)

EPISODE_SECONDS = 8.0
HEAD_PORT = 6391


def run(quick: bool = False) -> list[Figure]:
    try:
        import ray  # noqa: F401, PLC0415 - optional extra: the area is skipped without it
    except ImportError:
        logger.warning("bench backends: Ray is not installed (pip install -e '.[ray]'); no Ray figures")
        return []
    isolated = _can_isolate()
    where = "loopback-only network namespace" if isolated else "addresses pinned to 127.0.0.1"
    command = [sys.executable, "-c", f"from rc_testbed.bench.backends import child; child({quick!r})"]
    if isolated:
        command = ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$@"', "sh", *command]
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_ADDRESS": ""}
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=1800)
    if done.returncode != 0:
        raise RuntimeError(f"bench backends: the child failed ({done.stderr.strip().splitlines()[-1:]})")
    t = json.loads(done.stdout.strip().splitlines()[-1])
    steady = f"steady state: (t(2n) - t(n)) / n over n = {{}} episodes of {EPISODE_SECONDS:g} s; {where}"
    one, two = steady.format(t["n_overhead"]), steady.format(t["n_throughput"])
    return [
        Figure("backends.local_episode_wall_s", t["local_1"], "s", f"baseline, one worker; {one}"),
        Figure(
            "backends.ray_overhead_per_episode",
            (t["ray_1"] - t["local_1"]) / t["local_1"],
            "fraction",
            f"(Ray - local) / local seconds per episode, one worker each; {one}",
        ),
        Figure("backends.local_two_workers_episodes_per_s", 1 / t["local_2"], "episodes/s", f"baseline; {two}"),
        Figure(
            "backends.ray_one_node_two_workers_ratio",
            t["local_2"] / t["ray_2"],
            "x local",
            f"episodes/s of a local Ray instance (2 CPUs) over the local backend's; {two}",
        ),
        Figure(
            "backends.ray_two_nodes_two_workers_ratio",
            t["local_2"] / t["ray_cluster_2"],
            "x local",
            f"head and one more node on 127.0.0.1, 1 CPU each, joined by address; {two}",
        ),
        Figure(
            "backends.ray_startup_s",
            t["ray_startup"],
            "s",
            f"a local Ray instance started and its first tiny job run (workers importing rc_testbed); {where}",
        ),
        Figure(
            "backends.ray_same_bytes",
            float(t["same_bytes"]),
            "bool",
            f"1: every Ray run wrote the local backend's episode files byte for byte; {where}",
        ),
    ]


def _can_isolate() -> bool:
    try:
        return subprocess.run(["unshare", "-n", "true"], capture_output=True, timeout=30).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def child(quick: bool) -> None:
    """Time the runs (in the isolated child); prints one JSON line of steady-state seconds per episode.

    Each configuration records n and then 2n episodes into fresh folders; (t(2n) - t(n)) / n
    is its time per episode once started, free of start-up costs (a pool's spawn, a Ray
    worker's first import), which `ray_startup` reports on its own.
    """
    logging.basicConfig(level=logging.WARNING)
    n_overhead, n_throughput = (2, 4) if quick else (6, 12)
    # Lane-keeping laps run the whole 8 s (an overtake may end at the pass): the shortest full episodes.
    config = CollectConfig(plan="laps", episodes=1, episode_seconds=EPISODE_SECONDS, seed=0)
    root = Path(tempfile.mkdtemp(prefix="rc_testbed-bench-backends-"))
    times: dict[str, float] = {"n_overhead": n_overhead, "n_throughput": n_throughput}
    warm_up = dataclasses.replace(config, episodes=2, episode_seconds=0.2)

    def wall(folder: str, backend: Backend, episodes: int) -> float:
        start = time.perf_counter()
        collect(root / folder, dataclasses.replace(config, episodes=episodes), progress=False, backend=backend)
        return time.perf_counter() - start

    def per_episode(name: str, backend: Backend, n: int) -> None:
        # On a shared machine a load change between the two runs can make the 2n run no slower than
        # the n run; such a pair says nothing, so it is run again (at most three pairs) rather than
        # reported as a zero or negative time.
        for _ in range(3):
            for folder in (f"{name}_n", f"{name}_2n"):
                shutil.rmtree(root / folder, ignore_errors=True)
            times[name] = (wall(f"{name}_2n", backend, 2 * n) - wall(f"{name}_n", backend, n)) / n
            if times[name] > 0:
                return
        raise RuntimeError(
            f"bench backends: {name}: {2 * n} episodes took no longer than {n} in three tries; "
            "the machine's load changed during the bench: run it again on a quieter machine"
        )

    try:
        collect(root / "warm_up_local", warm_up, progress=False)  # imports, models and GL, as Ray's warm-up below
        per_episode("local_1", Backend(workers=1), n_overhead)
        per_episode("local_2", Backend(workers=2), n_throughput)
        start = time.perf_counter()
        with session(Backend("ray", workers=2)):
            collect(root / "warm_up_ray", warm_up, progress=False, backend=Backend("ray", workers=2))
            times["ray_startup"] = time.perf_counter() - start
            per_episode("ray_1", Backend("ray", workers=1), n_overhead)
            per_episode("ray_2", Backend("ray", workers=2), n_throughput)
        address, nodes = _start_cluster()
        try:
            with session(Backend("ray", workers=2, ray_address=address)):
                _wait_for_nodes(2)
                per_episode("ray_cluster_2", Backend("ray", workers=2, ray_address=address), n_throughput)
        finally:
            for node in reversed(nodes):  # `ray start --block` stops what it started on SIGTERM
                node.terminate()
                node.wait(timeout=120)
        times["same_bytes"] = all(
            _same_episodes(root / f"{name}_2n", root / f"{reference}_2n")
            for name, reference in (("ray_1", "local_1"), ("ray_2", "local_2"), ("ray_cluster_2", "local_2"))
        )
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print(json.dumps(times))


def _start_cluster() -> tuple[str, list[subprocess.Popen]]:
    """A head and a second node on 127.0.0.1, one CPU each, in the foreground; (address to join, processes).

    `ray start --block` keeps each node tied to its process, so stopping them stops
    this cluster only (`ray stop` would stop every Ray node of the machine).
    """
    ray = str(Path(sys.executable).parent / "ray")
    common = ["--node-ip-address=127.0.0.1", "--num-cpus=1", "--disable-usage-stats", "--block"]
    address = f"127.0.0.1:{HEAD_PORT}"
    head = [ray, "start", "--head", f"--port={HEAD_PORT}", "--include-dashboard=false", *common]
    nodes = [subprocess.Popen(head, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    deadline = time.monotonic() + 120
    while not _port_open(HEAD_PORT):
        if time.monotonic() > deadline or nodes[0].poll() is not None:
            raise RuntimeError("bench backends: the Ray head did not start")
        time.sleep(0.2)
    second = [ray, "start", f"--address={address}", *common]
    nodes.append(subprocess.Popen(second, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    return address, nodes


def _port_open(port: int) -> bool:
    with socket.socket() as probe:
        probe.settimeout(1.0)
        return probe.connect_ex(("127.0.0.1", port)) == 0


def _wait_for_nodes(count: int, timeout_s: float = 120.0) -> None:
    import ray  # noqa: PLC0415 - optional extra, present when this runs

    deadline = time.monotonic() + timeout_s
    while sum(node["Alive"] for node in ray.nodes()) < count:
        if time.monotonic() > deadline:
            raise RuntimeError(f"bench backends: fewer than {count} Ray nodes joined")
        time.sleep(0.5)


def _same_episodes(ours: Path, reference: Path) -> bool:
    names = sorted(p.name for p in (reference / "episodes").iterdir())
    return names == sorted(p.name for p in (ours / "episodes").iterdir()) and all(
        (ours / "episodes" / n).read_bytes() == (reference / "episodes" / n).read_bytes() for n in names
    )

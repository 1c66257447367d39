"""Where episode and trial jobs run: local worker processes, or the tasks of a Ray cluster.

Collection, DAgger rounds and evaluations are lists of independent jobs (one episode
or one trial each, the unit that resumes). `run_jobs(work, jobs, backend, shared)`
runs `work(job, shared)` for every job and yields the results in completion order:

- ``local`` (the default): in this process for one worker, else in a `spawn` pool of
  `workers` processes (`rc_testbed.workers`).
- ``ray``: one Ray task per job, each asking for one CPU (and `gpus_per_task` GPUs).
  Without an address (`ray_address`, else the RAY_ADDRESS variable) a local Ray
  instance with `workers` CPUs is started for the job, bound to 127.0.0.1 and stopped
  at the end; with one, the job joins that cluster and keeps at most `workers` tasks
  in flight.

`shared` (for example a policy checkpoint as a `ShippedFile`) goes to the workers once
per run, not once per job: a pool initializer for local processes, one `ray.put` for
Ray (each node fetches it once). Jobs return their results to the caller, which
writes every file itself: a worker needs no view of the output folder, and a worker
that dies mid-job leaves nothing behind. Ray retries a job whose worker process or
node died (`RAY_TASK_RETRIES`); an error raised by the job itself is not retried.
Ctrl-C (KeyboardInterrupt) cancels every job not yet finished.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import tempfile
from collections.abc import Callable, Generator, Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from rc_testbed import interrupts
from rc_testbed.atomic import write_atomic
from rc_testbed.errors import ConfigError, RCTestbedError
from rc_testbed.workers import pool as worker_pool

logger = logging.getLogger(__name__)

BACKENDS = ("local", "ray")
RAY_TASK_RETRIES = 3  # re-runs of a job whose worker process or node died
RAY_INSTALL_HINT = 'pip install "rc-testbed[ray]" (from a checkout: pip install -e ".[ray]")'
LOCAL_MAX_TASKS_PER_CHILD = 8  # a fresh process now and then keeps leaks of GL drivers bounded


class BackendUnavailable(RCTestbedError, RuntimeError):
    """The backend asked for cannot be used here (Ray not installed, no cluster at the address)."""


@dataclass(frozen=True)
class Backend:
    """How jobs are run; not part of any artefact's meaning (results do not depend on it)."""

    kind: str = "local"
    workers: int = 1  # processes (local), CPUs of the local instance or tasks in flight (ray)
    ray_address: str | None = None  # None: RAY_ADDRESS, else a local instance
    gpus_per_task: float = 0.0  # ray only: GPUs each task asks for (rendering uses the one it gets)

    def __post_init__(self):
        if self.kind not in BACKENDS:
            raise ConfigError(f"backend must be one of {BACKENDS}, got {self.kind!r}")
        if self.workers < 1:
            raise ConfigError(f"workers must be >= 1, got {self.workers}")
        if not self.gpus_per_task >= 0:
            raise ConfigError(f"gpus per task must be >= 0, got {self.gpus_per_task}")
        if self.kind == "local" and (self.ray_address or self.gpus_per_task):
            raise ConfigError("--ray-address and --gpus-per-task need --backend ray")

    def to_dict(self) -> dict:
        return asdict(self)


def run_jobs(
    work: Callable[[Any, Any], Any],
    jobs: Iterable,
    backend: Backend,
    shared: Any = None,
    recycle_after: int | None = LOCAL_MAX_TASKS_PER_CHILD,
) -> Iterator:
    """`work(job, shared)` for every job, yielded in completion order (see the module docstring).

    `work` must be a module-level function (workers import it by name). `recycle_after`:
    jobs after which a local worker process is replaced (None: never; a worker that
    loads a network each time it starts is better kept).
    """
    jobs = list(jobs)
    if not jobs:
        return
    if backend.kind == "ray":
        results = _run_ray(work, jobs, backend, shared)
    elif backend.workers <= 1 or len(jobs) == 1:
        results = (work(job, shared) for job in jobs)
    else:
        results = _run_pool(work, jobs, backend.workers, shared, recycle_after)
    # A Ctrl-C that a destructor swallowed (rc_testbed.interrupts) still ends the run: before the
    # first job, and after each result once the caller has kept it (finished work is never dropped).
    interrupts.raise_if_requested()
    try:
        for result in results:
            yield result
            interrupts.raise_if_requested()
    finally:
        results.close()  # a pool is terminated, Ray tasks cancelled, before the interrupt goes on


# ----------------------------------------------------------------------------- local processes

_WORKER_SHARED: Any = None


def _set_shared(shared: Any) -> None:
    global _WORKER_SHARED
    _WORKER_SHARED = shared


def _call_with_shared(call: tuple[Callable, Any]) -> Any:
    work, job = call
    return work(job, _WORKER_SHARED)


def _run_pool(work, jobs: list, workers: int, shared: Any, recycle_after: int | None) -> Generator:
    pool = worker_pool(min(workers, len(jobs)), maxtasksperchild=recycle_after, setup=_set_shared, setup_args=(shared,))
    try:
        yield from pool.imap_unordered(_call_with_shared, [(work, job) for job in jobs])
    except BaseException:
        pool.terminate()
        raise
    # Not `with pool` (which terminates): terminating a pool whose workers were just
    # recycled (maxtasksperchild) could wait forever on its task queue's lock.
    pool.close()
    pool.join()


# ----------------------------------------------------------------------------- Ray


def import_ray():
    """The `ray` module, or BackendUnavailable saying how to install it."""
    try:
        import ray  # noqa: PLC0415 - optional extra, imported only for --backend ray
    except ImportError:
        raise BackendUnavailable(f"--backend ray needs Ray, which is not installed: {RAY_INSTALL_HINT}") from None
    return ray


def ray_address(backend: Backend) -> str | None:
    return backend.ray_address or os.environ.get("RAY_ADDRESS") or None


def _connect(ray, backend: Backend) -> bool:
    """Initialise Ray for this job; True when this call started it (and must stop it)."""
    if ray.is_initialized():  # a library user's own session: use it as it is
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    address = ray_address(backend)
    common = {"include_dashboard": False, "logging_level": logging.WARNING, "configure_logging": True}
    try:
        if address:
            ray.init(address=address, **common)
        else:
            # A local instance stays on loopback: nothing of it is reachable from the network.
            ray.init(address="local", num_cpus=backend.workers, _node_ip_address="127.0.0.1", **common)
    except (ConnectionError, RuntimeError, ValueError) as err:
        where = f"the Ray cluster at {address}" if address else "a local Ray instance"
        first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise BackendUnavailable(
            f"could not start or join {where} ({first_line}); check `ray status`"
            + (" on the head node, or drop --ray-address to run a local instance" if address else "")
        ) from None
    return True


@contextlib.contextmanager
def session(backend: Backend) -> Iterator[None]:
    """Keep one Ray connection (or local instance) for several `run_jobs` calls, e.g. every cell of a matrix.

    Nothing to do for the local backend.
    """
    if backend.kind != "ray":
        yield
        return
    ray = import_ray()
    started = _connect(ray, backend)
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def _ray_task(work, job, shared):
    """What a Ray worker runs: pick the EGL device of the GPU Ray assigned, then the job."""
    import ray  # noqa: PLC0415 - runs on a Ray worker, where ray is installed

    gpu_ids = ray.get_gpu_ids()
    if gpu_ids:
        # MuJoCo's EGL back end renders on MUJOCO_EGL_DEVICE_ID; Ray pins CUDA_VISIBLE_DEVICES.
        os.environ["MUJOCO_EGL_DEVICE_ID"] = str(gpu_ids[0])
    return work(job, shared)


def _run_ray(work, jobs: list, backend: Backend, shared: Any) -> Generator:
    ray = import_ray()
    started = _connect(ray, backend)
    remote = ray.remote(_ray_task).options(
        num_cpus=1, num_gpus=backend.gpus_per_task, max_retries=RAY_TASK_RETRIES, retry_exceptions=False
    )
    pending: list = []
    try:
        shared_ref = ray.put(shared)  # once per run; tasks receive it resolved
        queue = list(reversed(jobs))
        in_flight = max(1, backend.workers)
        while queue or pending:
            while queue and len(pending) < in_flight:
                pending.append(remote.remote(work, queue.pop(), shared_ref))
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


# ----------------------------------------------------------------------------- shipping a file


@dataclass(frozen=True)
class ShippedFile:
    """A file's bytes, sent to workers that may not see the caller's file system.

    `local_path()` on a worker gives a path holding exactly these bytes: the original
    path when it is there with the same content (this machine, or a shared file
    system), else a copy in the temporary folder under the same two last path parts
    (so names derived from `parent/name` read the same on every node).
    """

    path: str
    sha256: str
    data: bytes

    @classmethod
    def read(cls, path) -> ShippedFile:
        data = Path(path).read_bytes()
        return cls(str(path), hashlib.sha256(data).hexdigest(), data)

    def local_path(self) -> Path:
        original = Path(self.path)
        if _file_sha256(original) == self.sha256:
            return original
        copy = Path(tempfile.gettempdir()) / "rc_testbed-shipped" / self.sha256 / original.parent.name / original.name
        if _file_sha256(copy) != self.sha256:
            copy.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(copy, lambda tmp: Path(tmp).write_bytes(self.data))
        return copy


_SHA_CACHE: dict[tuple[str, int, int], str] = {}


def _file_sha256(path: Path) -> str | None:
    """SHA-256 of a file, cached per (path, mtime, size) in this process; None when it is not there."""
    try:
        stat = path.stat()
    except OSError:
        return None
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if key not in _SHA_CACHE:
        _SHA_CACHE[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return _SHA_CACHE[key]

"""Worker processes that behave: spawned, quiet on Ctrl-C, and gone when their parent is.

Collection and evaluation fan episodes out to a `spawn` pool (a forked GL context is
not safe). Two things a plain pool gets wrong for a command-line tool:

- Ctrl-C reaches the whole process group, so every worker would print its own
  KeyboardInterrupt traceback; workers ignore SIGINT and the parent, which
  handles it, terminates them.
- A parent killed with SIGKILL leaves its workers running to the end of their
  episode and failing on the broken result pipe; on Linux each worker asks the
  kernel (prctl PR_SET_PDEATHSIG) for a signal the moment its parent dies, and exits
  on it. Elsewhere it watches its parent's PID from a daemon thread. The kernel sends
  that signal when the *thread* that started the worker ends, too: the pool starts
  replacement workers (maxtasksperchild) from a helper thread that ends when the pool
  closes, so the worker exits only when its parent process is really gone. (A plain
  SIGTERM there once killed idle replacements holding the pool's queue lock, and the
  parent then waited forever to terminate the pool.)
"""

from __future__ import annotations

import ctypes
import functools
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable

_PR_SET_PDEATHSIG = 1
_PARENT_DEATH_SIGNAL = signal.SIGUSR1  # not SIGTERM: Pool.terminate() sends that one and must win
_PARENT_POLL_S = 1.0


def pool(
    processes: int,
    maxtasksperchild: int | None = None,
    setup: Callable[..., None] | None = None,
    setup_args: tuple = (),
):
    """A spawn-context `multiprocessing.Pool` whose workers end with their parent.

    `setup(*setup_args)` runs once in every worker as it starts (what all its jobs share).
    """
    context = multiprocessing.get_context("spawn")
    return context.Pool(
        processes=processes,
        maxtasksperchild=maxtasksperchild,
        initializer=_init_worker,
        initargs=(os.getpid(), setup, setup_args),
    )


def _init_worker(parent_pid: int, setup: Callable[..., None] | None = None, setup_args: tuple = ()) -> None:
    if setup is not None:
        setup(*setup_args)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(_PARENT_DEATH_SIGNAL, functools.partial(_on_parent_death_signal, parent_pid))
    # The result pipe breaks a moment before the signal arrives: a worker then sending its
    # result would print a BrokenPipe traceback. Once the parent is gone, stderr ends the worker.
    sys.stderr = _EndWhenOrphaned(sys.stderr, parent_pid)
    if not _ask_kernel_for_sigterm_on_parent_death():
        threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    # The parent may have died before the request above took effect.
    if os.getppid() != parent_pid:
        os._exit(0)


def _ask_kernel_for_sigterm_on_parent_death() -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(_PARENT_DEATH_SIGNAL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


class _EndWhenOrphaned:
    """A stream that exits the process quietly instead of writing once the parent has died."""

    def __init__(self, stream, parent_pid: int):
        self._stream, self._parent_pid = stream, parent_pid

    def write(self, text: str) -> int:
        if os.getppid() != self._parent_pid:
            os._exit(0)
        return self._stream.write(text)

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def _on_parent_death_signal(parent_pid: int, signum: int, frame: object) -> None:
    if os.getppid() != parent_pid:  # the parent process is gone, not just the thread that started us
        os._exit(0)


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(_PARENT_POLL_S)
    os._exit(0)

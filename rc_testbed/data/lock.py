"""One writer per dataset folder: an OS file lock that the kernel releases when its holder dies.

`collect` and `dagger` hold it from the moment they open a dataset until they return.
A second writer is refused at once with the holder's PID, instead of the two deleting
each other's in-progress files. `flock` locks belong to the open file description, so
a crashed or SIGKILLed holder never leaves a stale lock behind; the PID written into
the file is only there to name the holder in the message.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from typing import TYPE_CHECKING

from rc_testbed.errors import RCTestbedError

if TYPE_CHECKING:
    from rc_testbed.atomic import StrPath

LOCK_FILENAME = ".writer.lock"


class DatasetBusy(RCTestbedError):
    """Another live process is writing into this dataset folder."""


class DatasetLock:
    """Exclusive, non-blocking writer lock on `dataset_dir` (a context manager)."""

    def __init__(self, dataset_dir: StrPath) -> None:
        self.path = Path(dataset_dir) / LOCK_FILENAME
        self._fd: int | None = None

    def acquire(self) -> DatasetLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_pid(fd)
            os.close(fd)
            who = f"process {holder}" if holder else "another process"
            raise DatasetBusy(
                f"{self.path.parent} is being written by {who}; wait for it to finish "
                "(or stop it), or write into another folder"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            # Closing drops the lock; the file stays (deleting it would race a new holder).
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DatasetLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode().strip()
        return int(text) if text else None
    except (OSError, ValueError):
        return None

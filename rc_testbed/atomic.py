"""The one way this project writes a file: all or nothing.

Every artefact (dataset metadata, episodes, checkpoints, results, reports) is written
under a unique temporary name in its own folder (so the rename never crosses a file
system and two writers never share a temporary), flushed to disk, and `os.replace`d
into place, which POSIX makes atomic: a reader, or a run resumed after a kill, sees
the old file or the complete new one, never half of one. The rename is fsynced too,
or a power cut could lose it. Files get the user's umask (0644 under 022), not
mkstemp's 0600, so a shared dataset stays readable.

A full disk is a user's problem, not a crash: the temporary is removed, the finished
files stay as they were, and `DiskFull` says which folder needs space.
"""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rc_testbed.errors import RCTestbedError

TMP_PREFIX = ".tmp-"  # temporaries start with this; readers skip them and resumes delete them
_NO_SPACE = {errno.ENOSPC, errno.EDQUOT}

# What the writers here accept as a path: a str or any os.PathLike (a Path).
StrPath = str | os.PathLike[str]


class DiskFull(RCTestbedError, OSError):
    """No space left for a file; nothing finished was touched."""

    def __init__(self, path: Path, detail: str = "") -> None:
        where = Path(path).parent
        free = _free_bytes(where)
        free_text = f" ({free / 1e6:.1f} MB free)" if free is not None else ""
        super().__init__(
            errno.ENOSPC,
            f"no space left in {where}{free_text} to write {Path(path).name}{detail}; free some space "
            "(or use another folder) and run the same command again: finished files are kept",
        )

    def __str__(self) -> str:
        return str(self.strerror)


def _free_bytes(folder: Path) -> int | None:
    try:
        return shutil.disk_usage(folder).free
    except OSError:
        return None


def ensure_free_space(path: Path, needed_bytes: int) -> None:
    """Refuse up front to start a write that cannot fit (HDF5 fails badly on a full disk)."""
    free = _free_bytes(Path(path).parent)
    if free is not None and free < needed_bytes:
        raise DiskFull(path, f" (it may need up to {needed_bytes / 1e6:.1f} MB)")


def umask() -> int:
    """The process umask, read without changing it (Linux: /proc/self/status) where possible."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    # Elsewhere the only way is to set it and put it back (a brief window for other threads).
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def new_file_mode() -> int:
    """The mode open() gives a new file (0644 under umask 022); mkstemp's temporaries are 0600."""
    return 0o666 & ~umask()


def fsync_dir(path: Path) -> None:
    """Make a rename inside `path` durable."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def write_atomic(path: StrPath, write: Callable[[Path], object]) -> Path:
    """Have `write(tmp_path)` create the file's content, then move it into place at `path`.

    `write` gets a fresh, empty temporary that already has the final mode; it may
    reopen it by name (h5py, torch.save do). On any failure the temporary is removed
    and `path` is untouched; ENOSPC/EDQUOT become `DiskFull`.
    """
    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f"{TMP_PREFIX}{path.name}.")
    tmp = Path(tmp_name)
    try:
        try:
            os.fchmod(fd, new_file_mode())
        finally:
            os.close(fd)
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        if err.errno in _NO_SPACE or "No space left" in str(err):
            raise DiskFull(path) from err
        raise
    except BaseException as err:
        tmp.unlink(missing_ok=True)
        # Libraries that wrap the OS error (torch's "unexpected pos", h5py's "Can't write data")
        # on a full disk: say so, as the OS would have.
        if _disk_looks_full(path):
            raise DiskFull(path) from err
        raise
    fsync_dir(path.parent)
    return path


def _disk_looks_full(path: Path) -> bool:
    free = _free_bytes(path.parent)
    return free is not None and free < 64 * 1024


def remove_stale_temporaries(folder: StrPath) -> list[Path]:
    """Delete the temporaries a killed writer left in `folder`; returns what was removed.

    A SIGKILL (or a power cut) between creating a temporary and renaming it leaves it
    behind; commands that resume call this when they start, while no other writer
    uses the folder.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    for path in folder.glob(TMP_PREFIX + "*"):
        path.unlink(missing_ok=True)
        removed.append(path)
    return removed


def write_text_atomic(path: StrPath, text: str) -> Path:
    """Write `text` (UTF-8) to `path` all at once."""
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def write_json_atomic(path: StrPath, value: Any, **dumps_kwargs: Any) -> Path:
    """Write `value` as JSON (indent 2 unless told otherwise, ending with a newline).

    NaN and infinities are not JSON (other tools refuse such files): they are written
    as null, which is what an undefined figure (R-squared of a constant target) is.
    """
    dumps_kwargs.setdefault("indent", 2)
    return write_text_atomic(path, json.dumps(finite_or_null(value), allow_nan=False, **dumps_kwargs) + "\n")


def finite_or_null(value: Any) -> Any:
    """`value` with every non-finite float (recursively, in dicts, lists and tuples) replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: finite_or_null(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_null(item) for item in value]
    return value


def save_torch_atomic(payload: Any, path: StrPath) -> Path:
    """torch.save `payload` to `path` all at once."""
    # Imported here: the data layer writes through this module and must not pay for torch.
    import torch  # noqa: PLC0415 - the data layer writes through here and must not pay for torch

    return write_atomic(path, lambda tmp: torch.save(payload, tmp))

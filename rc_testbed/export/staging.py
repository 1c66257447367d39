"""An export is built beside its target and renamed into place: killed half-way, it leaves nothing finished-looking.

Both formats write many files (Parquet, MP4, JPEG, catalogs); one rename of the whole
folder is the only step that makes an export visible, after the files reached the disk.
"""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from rc_testbed.atomic import TMP_PREFIX, DiskFull, fsync_dir, umask
from rc_testbed.errors import ConfigError


def check_target(out: Path, what: str) -> None:
    """ConfigError (one line) unless `out` is free: absent, or an empty folder."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out} is a file: choose a new --out folder for the {what}")
    if out.is_dir() and any(out.iterdir()):
        raise ConfigError(f"{out} exists and is not empty: choose a new --out folder, or delete it and run again")


@contextmanager
def staged_folder(out: Path, what: str) -> Iterator[Path]:
    """A temporary sibling of `out` to write into; it becomes `out` when the block ends normally.

    On any exception the temporary folder is deleted (a full disk becomes DiskFull, one
    line) and `out` is left as it was. Writers holding open files close them first (an
    `except` inside the block runs before this one).
    """
    check_target(out, what)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f"{TMP_PREFIX}{out.name}."))
    try:
        os.chmod(tmp, 0o777 & ~umask())  # mkdtemp's 0700 would hide a shared export
        yield tmp
        os.sync()  # the files reach the disk before the rename that makes them a finished export
        if out.is_dir():
            out.rmdir()  # empty, as checked above
        os.replace(tmp, out)
    except BaseException as err:
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(err, OSError) and not isinstance(err, DiskFull) and err.errno in (errno.ENOSPC, errno.EDQUOT):
            raise DiskFull(out) from err
        raise
    fsync_dir(out.parent)


def folder_bytes(path: Path) -> int:
    """Bytes of every file under `path` (an export's size on disk)."""
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())

"""Check a whole dataset: every episode file readable, on schema, and equal to its checksums.

Bits flip (a bad disk, a truncated copy, a sync tool that gave up half way) and a
flipped bit in a label or in `qpos` changes what a network learns without any error.
Schema version 2 stores a SHA-256 per column; `verify_dataset` reads every column
of every episode back and names each file that fails, so it can be deleted and
re-collected (collection resumes and rewrites only missing episodes).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rc_testbed.atomic import TMP_PREFIX, StrPath
from rc_testbed.data import schema
from rc_testbed.data.reader import read_episode
from rc_testbed.data.schema import DatasetError
from rc_testbed.data.writer import episode_path, episodes_dir, finished_episodes, read_meta


@dataclass
class VerifyReport:
    dataset_dir: Path
    checked: int = 0
    without_checksums: int = 0  # schema version 1 files: readable, but nothing to compare against
    damaged: dict[str, str] = field(default_factory=dict)  # file name -> why
    stray: list[str] = field(default_factory=list)  # files in episodes/ that are not episodes

    @property
    def ok(self) -> bool:
        return not self.damaged


def verify_dataset(dataset_dir: StrPath, progress: Callable[[str], object] | None = None) -> VerifyReport:
    """Read back every episode of `dataset_dir`; `progress(name)` is called before each file."""
    root = Path(dataset_dir)
    if not root.is_dir():
        raise DatasetError(f"dataset folder {root} does not exist")
    meta = read_meta(root)
    schema.check_readable(meta.get("schema_version"), root, "dataset ")
    report = VerifyReport(root)
    indices = sorted(finished_episodes(root))
    names = {episode_path(root, i).name for i in indices}
    folder = episodes_dir(root)
    if folder.is_dir():
        report.stray = sorted(
            p.name for p in folder.iterdir() if p.name not in names and not p.name.startswith(TMP_PREFIX)
        )
    for index in indices:
        path = episode_path(root, index)
        if progress is not None:
            progress(path.name)
        report.checked += 1
        try:
            episode = read_episode(path)
        except DatasetError as err:
            report.damaged[path.name] = _reason(err)
            continue
        if episode["attrs"].get("schema_version", 0) < 2:
            report.without_checksums += 1
        elif int(episode["attrs"].get("episode_index", -1)) != index:
            report.damaged[path.name] = f"holds episode {episode['attrs'].get('episode_index')}, not {index}"
    return report


def _reason(err: DatasetError) -> str:
    text = str(err)
    # read_episode's message is "<path>: cannot read episode (<why>). The file is damaged ...": keep <why>.
    if "cannot read episode (" in text:
        return text.split("cannot read episode (", 1)[1].rsplit("). The file", 1)[0]
    return text

"""The on-disk dataset of the scripted expert's driving (schema: SCHEMA.md).

Writing: `init_dataset`, `write_episode` (atomic), `finished_episodes` (resume).
Reading: `open_dataset` gives flat in-memory arrays with frame-stack `windows`
and `stack`; `read_episode` reads one file completely. `summarize` reports the
composition. Nothing here knows about tasks or learning.
"""

from rc_testbed.data.reader import Dataset, open_dataset, read_episode
from rc_testbed.data.schema import MODE_CODES, MODE_NAMES, SCHEMA_VERSION, DatasetError
from rc_testbed.data.summary import format_summary, summarize
from rc_testbed.data.writer import finished_episodes, init_dataset, write_episode

__all__ = [
    "Dataset",
    "DatasetError",
    "MODE_CODES",
    "MODE_NAMES",
    "SCHEMA_VERSION",
    "finished_episodes",
    "format_summary",
    "init_dataset",
    "open_dataset",
    "read_episode",
    "summarize",
    "write_episode",
]

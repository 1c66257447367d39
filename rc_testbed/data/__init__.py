"""The on-disk dataset of the scripted expert's driving (schema: SCHEMA.md).

Writing: `init_dataset`, `write_episode` (atomic), or `encode_episode` in a worker and
`write_episode_file` by the process that owns the dataset; `finished_episodes` (resume).
Reading: `open_dataset` gives flat in-memory arrays with frame-stack `windows`
and `stack`; `read_episode` reads one file completely. `summarize` reports the
composition. Nothing here knows about tasks or learning.
"""

from rc_testbed.data.reader import Dataset, open_dataset, read_episode
from rc_testbed.data.schema import MODE_CODES, MODE_NAMES, SCHEMA_VERSION, DatasetError
from rc_testbed.data.summary import format_summary, summarize
from rc_testbed.data.writer import encode_episode, finished_episodes, init_dataset, write_episode, write_episode_file

__all__ = [
    "Dataset",
    "encode_episode",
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
    "write_episode_file",
]

"""How rc_testbed talks while it works: standard `logging`, one convention for every command.

Library modules log to `logging.getLogger(__name__)` (all under "rc_testbed") and never
print; a program that imports rc_testbed decides what it sees, as with any library.
The command line calls `configure`: messages go to stderr as plain lines (results
go to stdout), INFO by default, WARNING and up with `--quiet` (which also turns off
the progress bars), DEBUG with `--verbose`.
"""

from __future__ import annotations

import logging
import sys

ROOT = "rc_testbed"
QUIET, NORMAL, VERBOSE = -1, 0, 1


def configure(verbosity: int = NORMAL) -> logging.Logger:
    """Send rc_testbed's log records to stderr at the level `verbosity` asks for (idempotent)."""
    logger = logging.getLogger(ROOT)
    level = {QUIET: logging.WARNING, NORMAL: logging.INFO}.get(verbosity, logging.DEBUG)
    logger.setLevel(level)
    if not any(getattr(handler, "_rc_testbed", False) for handler in logger.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(message)s"))
        handler._rc_testbed = True  # type: ignore[attr-defined]  # marks the handler this function owns
        logger.addHandler(handler)
    logger.propagate = False
    return logger

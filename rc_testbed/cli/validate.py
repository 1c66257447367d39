"""Up-front checks of command-line values: each failure is one ArgumentError line that names the flag.

Commands call these before any work starts, so a bad value never costs a
half-finished run, never leaves an empty output folder and never ends in a
traceback. None of them creates anything on disk.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from rc_testbed.errors import ArgumentError

SEED_MAX = 2**31 - 1  # seeds feed numpy and torch generators; a 31-bit seed fits both everywhere


def int_range(flag: str, value: int, low: int, high: int | None = None) -> int:
    """An integer in [low, high] (no upper bound when high is None)."""
    if value < low or (high is not None and value > high):
        allowed = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ArgumentError(f"{flag} must be an integer {allowed}, got {value}")
    return value


def seed(flag: str, value: int, high: int = SEED_MAX, why: str = "") -> int:
    if not 0 <= value <= high:
        raise ArgumentError(f"{flag} must be a seed in [0, {high}]{why}, got {value}")
    return value


def positive(flag: str, value: float, high: float | None = None, unit: str = "") -> float:
    """A finite number > 0 (and <= high when given)."""
    if not (math.isfinite(value) and value > 0) or (high is not None and value > high):
        allowed = "a finite number > 0" if high is None else f"a number in (0, {high:g}]"
        raise ArgumentError(f"{flag} must be {allowed}{unit}, got {value}")
    return value


def non_negative(flag: str, value: float, unit: str = "") -> float:
    if not (math.isfinite(value) and value >= 0):
        raise ArgumentError(f"{flag} must be a finite number >= 0{unit}, got {value}")
    return value


def fraction(flag: str, value: float) -> float:
    """A probability in [0, 1] (NaN fails)."""
    if not 0.0 <= value <= 1.0:
        raise ArgumentError(f"{flag} must be a probability in [0, 1], got {value}")
    return value


def device(flag: str, value: str) -> str:
    """'cuda' only where torch sees a CUDA device."""
    if value == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise ArgumentError(
                f"{flag} cuda: torch sees no CUDA device (torch.cuda.is_available() is False); "
                f"use {flag} cpu, or {flag} auto to take a GPU when there is one"
            )
    return value


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(path.anchor or ".")


def _check_creatable(flag: str, path: Path, what: str) -> None:
    """`path` does not exist: its nearest existing ancestor must be a writable folder."""
    base = _nearest_existing(path.absolute())
    if not base.is_dir():
        raise ArgumentError(f"{flag} {path}: cannot create the {what}, {base} is a file, not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ArgumentError(
            f"{flag} {path}: cannot create the {what}, {base} is not writable; choose a location you can write to"
        )


def output_dir(flag: str, path) -> Path:
    """A folder that exists and is writable, or that can be created (nothing is created here)."""
    p = Path(path)
    if os.path.lexists(p) and not p.is_dir():
        raise ArgumentError(f"{flag} {p} is an existing file, not a folder: give a folder (new or existing)")
    if p.is_dir():
        if not os.access(p, os.W_OK | os.X_OK):
            raise ArgumentError(f"{flag} {p} is not writable; choose a folder you can write to")
        return p
    _check_creatable(flag, p, "folder")
    return p


def finished_output(out: Path, patterns: tuple[str, ...]) -> list[Path]:
    """Files in `out` matching any of the glob `patterns` (what a finished run of a command leaves)."""
    if not out.is_dir():
        return []
    return sorted({path for pattern in patterns for path in out.glob(pattern) if path.is_file()})


def refuse_finished_output(flag: str, out: Path, patterns: tuple[str, ...], what: str, overwrite: bool) -> list[Path]:
    """Refuse an `out` that holds a finished `what` unless `overwrite`; returns the files that would be replaced.

    The command removes them itself, once its inputs are known to be good (a failed start
    must not cost the old results).
    """
    held = finished_output(out, patterns)
    if held and not overwrite:
        names = ", ".join(str(path.relative_to(out)) for path in held[:4]) + (", ..." if len(held) > 4 else "")
        raise ArgumentError(
            f"{flag} {out} already holds {what} ({names}): pass --overwrite to replace it, or choose another folder"
        )
    return held


def output_file(flag: str, path) -> Path:
    """A file path that can be written: not a folder, in a folder that exists or can be created."""
    p = Path(path)
    if p.is_dir():
        raise ArgumentError(f"{flag} {p} is a folder; give a file name")
    if os.path.lexists(p):
        if not os.access(p, os.W_OK) or not os.access(p.absolute().parent, os.W_OK | os.X_OK):
            raise ArgumentError(f"{flag} {p} is not writable; choose a file you can write to")
        return p
    _check_creatable(flag, p, "file")
    return p


def input_file(flag: str, path, hint: str = "") -> Path:
    """An existing, readable regular file."""
    p = Path(path)
    if not p.exists():
        raise ArgumentError(f"{flag} {p} does not exist{'; ' + hint if hint else ''}")
    if not p.is_file():
        raise ArgumentError(f"{flag} {p} is not a file{'; ' + hint if hint else ''}")
    if not os.access(p, os.R_OK):
        raise ArgumentError(f"{flag} {p} is not readable")
    return p


def policy_checkpoint(flag: str, path, hint: str = "train one with `rc-testbed train`") -> dict:
    """The policy checkpoint dict at `path`, or one line saying why it is not one."""
    from rc_testbed.policy.checkpoint import CheckpointMismatch, load_checkpoint

    input_file(flag, path, hint)
    try:
        return load_checkpoint(path)
    except CheckpointMismatch as err:
        raise ArgumentError(f"{flag} {err}") from None


def build(cls, **kwargs):
    """`cls(**kwargs)`; a ValueError from its own checks (a setting the flag checks do not cover) becomes one line."""
    try:
        return cls(**kwargs)
    except ArgumentError:
        raise
    except ValueError as err:
        raise ArgumentError(f"{err}") from None
